//! Messages on zenoh: a message crosses machines as its own bytes (the `repr(C)` layout the
//! Python package also reads, [`navone_ipc::messages::layout`]), a map or camera
//! frame as its header's bytes followed by the payload. The attachment carries the sender's
//! `CLOCK_MONOTONIC` at sending and the iceoryx2 type name, so a receiver refuses a message
//! of another type or version, and moves the stamps into its own clock (two machines'
//! monotonic clocks share no origin; the transit time counts as zero).

use navone_ipc::messages::{
    ControllerStatusMsg, FrameHeader, InstructionMsg, MapHeader, PlanMsg, PoseMsg, ReplanMsg,
    VelocityMsg,
};
use navone_ipc::ZeroCopySend;
use thiserror::Error;

#[derive(Debug, Error, PartialEq)]
pub enum WireError {
    #[error("no attachment; expected the sender's clock and type name")]
    NoAttachment,
    #[error("type {found:?}; expected {expected:?}")]
    WrongType { expected: String, found: String },
    #[error("{found} bytes; expected {expected}")]
    Size { expected: usize, found: usize },
}

/// A message that crosses machines as its bytes.
///
/// # Safety
/// The type is `repr(C)` without padding (a layout test checks every message) and every bit
/// pattern of its bytes is a value of it: integers, floats, byte arrays and wire codes
/// (`u32`s that validation checks), nothing else.
pub unsafe trait Plain: Copy + ZeroCopySend + 'static {
    /// Moves every `CLOCK_MONOTONIC` field by `by_ns` (0 stays 0: not set).
    fn shift_clock(&mut self, by_ns: i64);
}

fn shifted(t: u64, by_ns: i64) -> u64 {
    match t {
        0 => 0,
        t => (t as i128 + by_ns as i128).max(1) as u64,
    }
}

macro_rules! plain {
    ($($t:ty => [$($f:ident),+]),+ $(,)?) => {$(
        // SAFETY: see the layout test `no_message_has_padding`; every field is an integer, a
        // float, a byte array or a wire code.
        unsafe impl Plain for $t {
            fn shift_clock(&mut self, by_ns: i64) {
                $(self.$f = shifted(self.$f, by_ns);)+
            }
        }
    )+};
}

plain! {
    PoseMsg => [stamp_ns],
    PlanMsg => [stamp_ns],
    VelocityMsg => [stamp_ns, deadline_ns],
    ControllerStatusMsg => [stamp_ns],
    InstructionMsg => [stamp_ns],
    ReplanMsg => [stamp_ns],
    MapHeader => [stamp_ns],
    FrameHeader => [stamp_ns],
}

/// The iceoryx2 type name of `T` (`navone::PoseMsg/v2`).
pub fn type_name<T: ZeroCopySend>() -> &'static str {
    // SAFETY: `type_name` only returns the name the derive was given.
    unsafe { <T as ZeroCopySend>::type_name() }
}

/// The bytes of a message.
pub fn bytes_of<T: Plain>(m: &T) -> &[u8] {
    // SAFETY: `Plain` types have no padding, so every byte is initialised.
    unsafe { std::slice::from_raw_parts((m as *const T).cast::<u8>(), size_of::<T>()) }
}

/// A message read back from the first `size_of::<T>()` bytes; the rest is returned (a map's
/// or frame's payload).
pub fn read<T: Plain>(bytes: &[u8], exact: bool) -> Result<(T, &[u8]), WireError> {
    let n = size_of::<T>();
    if bytes.len() < n || (exact && bytes.len() != n) {
        return Err(WireError::Size {
            expected: n,
            found: bytes.len(),
        });
    }
    // SAFETY: `n` bytes are there and every bit pattern is a `T` (`Plain`); unaligned read.
    let m = unsafe { std::ptr::read_unaligned(bytes.as_ptr().cast::<T>()) };
    Ok((m, &bytes[n..]))
}

/// The attachment of a message of type `type_name` (see [`type_name`]) sent at `sent_ns`.
pub fn attachment(type_name: &str, sent_ns: u64) -> Vec<u8> {
    let mut a = sent_ns.to_le_bytes().to_vec();
    a.extend_from_slice(type_name.as_bytes());
    a
}

/// Checks an attachment against `T` and returns the sender's clock at sending.
pub fn check_attachment<T: ZeroCopySend>(a: Option<&[u8]>) -> Result<u64, WireError> {
    let a = a.filter(|a| a.len() >= 8).ok_or(WireError::NoAttachment)?;
    let (clock, name) = a.split_at(8);
    let expected = type_name::<T>();
    if name != expected.as_bytes() {
        return Err(WireError::WrongType {
            expected: expected.into(),
            found: String::from_utf8_lossy(name).into_owned(),
        });
    }
    Ok(u64::from_le_bytes(clock.try_into().expect("8 bytes")))
}

#[cfg(test)]
mod tests {
    use super::*;
    use navone_runtime::Pose;

    #[test]
    fn a_message_round_trips_through_its_bytes_and_moves_into_the_receivers_clock() {
        let mut v = VelocityMsg {
            stamp_ns: 1_000,
            seq: 3,
            v: 0.4,
            w: -0.1,
            deadline_ns: 1_500,
        };
        let (back, rest) = read::<VelocityMsg>(bytes_of(&v), true).unwrap();
        assert_eq!((back, rest.len()), (v, 0));
        v.shift_clock(-400);
        assert_eq!((v.stamp_ns, v.deadline_ns), (600, 1_100));
        let p = PoseMsg::new(&Pose::from_yaw(1.0, 0.0, 2.0, 0.3), 1, 0);
        let mut q = p;
        q.shift_clock(5);
        assert_eq!(q.stamp_ns, 0, "an unset stamp stays unset");
    }

    #[test]
    fn a_message_of_another_type_or_size_is_refused() {
        let a = attachment(type_name::<PoseMsg>(), 42);
        assert_eq!(check_attachment::<PoseMsg>(Some(&a)), Ok(42));
        let e = check_attachment::<PlanMsg>(Some(&a)).unwrap_err();
        assert!(e.to_string().contains("navone::PoseMsg/v2"), "{e}");
        assert_eq!(
            check_attachment::<PoseMsg>(None),
            Err(WireError::NoAttachment)
        );
        let short = read::<PoseMsg>(&[0u8; 10], true).unwrap_err();
        assert_eq!(
            short,
            WireError::Size {
                expected: 80,
                found: 10
            }
        );
        assert!(read::<PoseMsg>(&[0u8; 81], true).is_err());
        assert_eq!(read::<MapHeader>(&[0u8; 60], false).unwrap().1.len(), 4);
    }
}
