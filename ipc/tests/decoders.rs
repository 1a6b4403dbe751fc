//! Every decoder of a message from another process on arbitrary input: it never panics, and
//! it accepts a sample only when the header and the payload agree.

use navone_ipc::messages::{
    read_frame_payload, read_map_payload, ControllerStatusMsg, FrameHeader, InstructionMsg,
    MapHeader, NodeStatusMsg, PlanMsg, PoseMsg, ReplanMsg, Validate, VelocityMsg,
};
use proptest::prelude::*;

/// Any bytes as a `T` (every message is plain data: any bit pattern is a value).
fn from_bytes<T: Copy>(bytes: &[u8]) -> T {
    assert!(bytes.len() >= std::mem::size_of::<T>());
    // SAFETY: T is a `#[repr(C)]` message of integers, floats and byte arrays, for which
    // every bit pattern is valid; read_unaligned copes with the byte buffer's alignment.
    unsafe { std::ptr::read_unaligned(bytes.as_ptr().cast::<T>()) }
}

fn sides() -> impl Strategy<Value = u32> {
    prop_oneof![0u32..64, Just(u32::MAX), Just(1 << 31), any::<u32>()]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn map_headers_and_payloads_of_any_size(
        w in sides(), h in sides(), mpp in any::<f64>(), len in 0usize..4096, fill in any::<u8>()
    ) {
        let header = MapHeader { width: w, height: h, meters_per_pixel: mpp, ..Default::default() };
        let payload = vec![fill; len];
        if let Ok(map) = read_map_payload(&header, &payload) {
            prop_assert_eq!(5 * map.width() as usize * map.height() as usize, len);
            prop_assert!(mpp.is_finite() && mpp > 0.0);
        }
    }

    #[test]
    fn frame_headers_and_payloads_of_any_size(
        bytes in proptest::collection::vec(any::<u8>(), std::mem::size_of::<FrameHeader>()),
        w in sides(), h in sides(), labels in 0u32..3, len in 0usize..2048
    ) {
        let mut header: FrameHeader = from_bytes(&bytes);
        header.width = w;
        header.height = h;
        header.has_labels = labels;
        let payload = vec![7u8; len];
        if let Ok(f) = read_frame_payload(&header, &payload) {
            let per_pixel = 5 + usize::from(labels == 1);
            prop_assert_eq!(per_pixel * w as usize * h as usize, len);
            prop_assert!(f.frame.depth.iter().all(|d| d.is_finite()));
        }
    }

    #[test]
    fn small_messages_of_any_bits_validate_without_panicking(
        bytes in proptest::collection::vec(any::<u8>(), 2048), now in any::<u64>()
    ) {
        let _ = from_bytes::<PoseMsg>(&bytes).validate(now);
        let _ = from_bytes::<VelocityMsg>(&bytes).validate(now);
        let _ = from_bytes::<ControllerStatusMsg>(&bytes).validate(now);
        let _ = from_bytes::<ReplanMsg>(&bytes).validate(now);
        let _ = from_bytes::<NodeStatusMsg>(&bytes).validate(now);
        let plan: PlanMsg = from_bytes(&bytes[..std::mem::size_of::<PlanMsg>().min(bytes.len())].repeat(8));
        if plan.validate(now).is_ok() {
            prop_assert!(plan.waypoints().iter().flatten().all(|v| v.is_finite()));
        }
        let text: InstructionMsg = from_bytes(&bytes.repeat(1));
        if text.validate(now).is_ok() {
            prop_assert!(text.text().is_ok());
        }
    }
}
