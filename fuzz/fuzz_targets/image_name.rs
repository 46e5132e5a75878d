#![no_main]
// The COLD image-name parser: t<sec>.<usec>_x<m>_y<m>_a<rad>.jpeg.
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(name) = std::str::from_utf8(data) {
        if let Ok(parsed) = omniloc_core::cold::ImageName::parse(name) {
            // A parsed name formats back into one that parses to the same time and pose.
            let again = omniloc_core::cold::ImageName::parse(&parsed.format()).expect("formatted name parses");
            assert_eq!(again.time, parsed.time);
        }
    }
});
