//! The map decoder on arbitrary bytes: the first bytes are the header (any bit pattern),
//! the rest the payload. It must never panic, and accept only a payload the header's size
//! fits exactly.
#![no_main]

use libfuzzer_sys::fuzz_target;
use navone_ipc::messages::{read_map_payload, MapHeader};

fuzz_target!(|data: &[u8]| {
    let n = std::mem::size_of::<MapHeader>();
    if data.len() < n {
        return;
    }
    // SAFETY: MapHeader is `#[repr(C)]` integers and floats: every bit pattern is a value.
    let header: MapHeader = unsafe { std::ptr::read_unaligned(data.as_ptr().cast()) };
    if let Ok(map) = read_map_payload(&header, &data[n..]) {
        assert_eq!(5 * map.width() as usize * map.height() as usize, data.len() - n);
    }
});
