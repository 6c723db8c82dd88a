//! Fuzz target for the loader entry point: any bytes, under any of the six
//! formats (chosen by the first byte) or by content detection, must give a
//! mesh or a typed error: no panic, no hang, no unbounded allocation.
#![no_main]

use heatseek_mesh::{load, Format, Input, LoadOptions};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some((&selector, bytes)) = data.split_first() else {
        return;
    };
    let format = Format::ALL.get(selector as usize % 8).copied();
    let opts = LoadOptions {
        // Small limits keep each execution fast; the checks are the same.
        max_vertices: 100_000,
        max_faces: 200_000,
        ..LoadOptions::default()
    };
    let _ = load(&Input::bytes(bytes).with_format(format), &opts);
});
