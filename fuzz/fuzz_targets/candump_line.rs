#![no_main]
//! candump lines: `parse_line` on arbitrary text (what parses must format and parse back to the
//! same frame, and its time is one a clock says), and the log codec on arbitrary bytes. The
//! parser is the core's own, reached through `gyrolat_core::fuzzing` (`--cfg fuzzing`).

use gyrolat_core::fuzzing;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        for line in text.split('\n') {
            fuzzing::candump_line(line);
        }
    }
    fuzzing::candump_log(data);
});
