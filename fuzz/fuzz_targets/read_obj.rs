#![no_main]

use libfuzzer_sys::fuzz_target;
use meshmend::mesh::io::Format;

#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| common::check(data, Format::Obj));
