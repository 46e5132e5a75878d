//! Each decoder's ms per image on one thread, best of five rounds of the same images (the
//! machines are noisy), beside zune-jpeg's full colour decode (what `image` decodes with).

use std::time::Instant;

fn best_ms(jpegs: &[Vec<u8>], mut decode: impl FnMut(&[u8])) -> f64 {
    let mut best = f64::MAX;
    for _ in 0..5 {
        let t = Instant::now();
        jpegs.iter().for_each(|j| decode(j));
        best = best.min(t.elapsed().as_secs_f64() * 1000.0 / jpegs.len() as f64);
    }
    best
}

fn zune(colorspace: zune_core::colorspace::ColorSpace) -> impl FnMut(&[u8]) {
    move |j| {
        let options = zune_core::options::DecoderOptions::default().jpeg_set_out_colorspace(colorspace);
        let mut d = zune_jpeg::JpegDecoder::new_with_options(zune_core::bytestream::ZCursor::new(j), options);
        d.decode().expect("zune-jpeg decodes");
    }
}

fn jpeg_decoder(denominator: u16) -> impl FnMut(&[u8]) {
    move |j| {
        let mut d = jpeg_decoder::Decoder::new(j);
        d.read_info().expect("a JPEG");
        let info = d.info().expect("read");
        d.scale(info.width / denominator, info.height / denominator).expect("scales");
        d.decode().expect("jpeg-decoder decodes");
    }
}

fn mozjpeg(eighths: u8, grey: bool) -> impl FnMut(&[u8]) {
    let mut out = Vec::new();
    move |j| {
        let mut d = mozjpeg::Decompress::new_mem(j).expect("a JPEG");
        d.scale(eighths);
        let mut started = if grey { d.grayscale() } else { d.rgb() }.expect("starts");
        out.resize(started.min_flat_buffer_size(), 0u8);
        started.read_scanlines_into(&mut out).expect("decodes");
        started.finish().expect("finishes");
    }
}

/// libjpeg-turbo through its TurboJPEG API (2.1, Debian 12's): a decode scaled to the size asked.
fn turbojpeg(denominator: i32, grey: bool) -> impl FnMut(&[u8]) {
    use turbojpeg_sys as tj;
    // SAFETY: one handle for this closure's life; every call passes buffers of the sizes the
    // header gives, as TurboJPEG's API asks.
    let handle = unsafe { tj::tjInitDecompress() };
    assert!(!handle.is_null());
    let mut out = Vec::new();
    move |j| unsafe {
        let (mut w, mut h, mut sub, mut cs) = (0, 0, 0, 0);
        let r = tj::tjDecompressHeader3(handle, j.as_ptr(), j.len() as _, &mut w, &mut h, &mut sub, &mut cs);
        assert_eq!(r, 0);
        let (w, h) = ((w + denominator - 1) / denominator, (h + denominator - 1) / denominator);
        let (format, channels) = if grey { (tj::TJPF_TJPF_GRAY, 1) } else { (tj::TJPF_TJPF_RGB, 3) };
        out.resize((w * h * channels) as usize, 0u8);
        let r = tj::tjDecompress2(handle, j.as_ptr(), j.len() as _, out.as_mut_ptr(), w, w * channels, h, format as i32, 0);
        assert_eq!(r, 0);
    }
}

fn main() {
    let dir = std::env::args().nth(1).expect("usage: jpeg-decoders DIR_OF_JPEGS");
    let mut paths: Vec<_> = std::fs::read_dir(&dir)
        .expect("a folder")
        .map(|e| e.expect("an entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "jpeg" || e == "jpg"))
        .collect();
    paths.sort();
    let jpegs: Vec<Vec<u8>> = paths.iter().take(100).map(|p| std::fs::read(p).expect("reads")).collect();
    use zune_core::colorspace::ColorSpace::{Luma, RGB};
    let baseline = best_ms(&jpegs, zune(RGB));
    println!("{} images from {dir}, one thread, best of 5", jpegs.len());
    let row = |name: &str, ms: f64| println!("{name:<44} {ms:>7.3} ms  {:>5.2}x", ms / baseline);
    row("zune-jpeg, colour (image's; the baseline)", baseline);
    row("zune-jpeg, grey (omniloc's)", best_ms(&jpegs, zune(Luma)));
    for d in [2, 4] {
        row(&format!("jpeg-decoder, colour 1/{d}"), best_ms(&jpegs, jpeg_decoder(d)));
    }
    for (name, grey) in [("colour", false), ("grey", true)] {
        for d in [1, 2, 4] {
            row(&format!("libjpeg-turbo (C, SIMD), {name} 1/{d}"), best_ms(&jpegs, turbojpeg(d, grey)));
        }
        for (eighths, d) in [(8, 1), (4, 2), (2, 4)] {
            row(&format!("mozjpeg (C, no SIMD), {name} 1/{d}"), best_ms(&jpegs, mozjpeg(eighths, grey)));
        }
    }
}
