//! The camera-frame decoder on arbitrary bytes: the first bytes are the header (any bit
//! pattern), the rest the payload. It must never panic, and accept only a payload the
//! header's size fits exactly, with finite depths.
#![no_main]

use libfuzzer_sys::fuzz_target;
use navone_ipc::messages::{read_frame_payload, FrameHeader};

fuzz_target!(|data: &[u8]| {
    let n = std::mem::size_of::<FrameHeader>();
    if data.len() < n {
        return;
    }
    // SAFETY: FrameHeader is `#[repr(C)]` integers and floats: every bit pattern is a value.
    let header: FrameHeader = unsafe { std::ptr::read_unaligned(data.as_ptr().cast()) };
    if let Ok(f) = read_frame_payload(&header, &data[n..]) {
        assert!(f.frame.depth.iter().all(|d| d.is_finite()));
        assert_eq!(f.frame.rgb.as_raw().len(), 3 * f.frame.depth.len());
    }
});
