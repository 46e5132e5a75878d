#![no_main]
// A frame's JPEG bytes, from any recording: the structure check, the grey decode (the luma plane
// alone, zune-jpeg called directly) and the colour decode must refuse what they cannot read
// without panicking, and agree on the size of what they both read; the grey then unwarps.
use libfuzzer_sys::fuzz_target;
use omniloc_core::cold::Calibration;
use omniloc_core::image::{check_jpeg, decode_grey, decode_rgb, PanoramaSize, Unwarper};

fuzz_target!(|data: &[u8]| {
    let _ = check_jpeg(data);
    let grey = decode_grey(data);
    let colour = decode_rgb(data);
    if let (Ok(g), Ok(c)) = (&grey, &colour) {
        assert_eq!(g.dimensions(), c.dimensions());
    }
    if let Ok(g) = grey {
        let size = PanoramaSize { rows: 8, columns: 32 };
        if let Ok(u) = Unwarper::new(&Calibration::centred(g.width(), g.height()), size) {
            let p = u.unwarp_grey(&g).expect("an image of the calibration's own size unwarps");
            assert!(p.data.iter().all(|v| (0.0..=1.0).contains(v)));
        }
    }
});
