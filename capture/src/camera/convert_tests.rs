//! Tests of the pixel conversions against published BT.601 values and a JPEG encoder.

use super::*;

fn uninit(n: usize) -> Vec<MaybeUninit<u8>> {
    vec![MaybeUninit::uninit(); n]
}

fn to_bytes(v: &[MaybeUninit<u8>]) -> Vec<u8> {
    // SAFETY: only called on the prefix a successful conversion wrote.
    v.iter().map(|b| unsafe { b.assume_init() }).collect()
}

fn near(a: &[u8], b: &[u8], tol: u8) -> bool {
    a.iter().zip(b).all(|(x, y)| x.abs_diff(*y) <= tol)
}

#[test]
fn yuyv_limited_range_matches_the_bt601_reference_colours() {
    // BT.601 studio-range YCbCr of the primaries (ITU-R BT.601 / Poynton's tables):
    // white 235/128/128, black 16/128/128, red 81/90/240, green 145/54/34,
    // blue 41/240/110. Each pair of pixels shares its chroma.
    let pairs: [([u8; 4], [u8; 3]); 5] = [
        ([235, 128, 235, 128], [255, 255, 255]),
        ([16, 128, 16, 128], [0, 0, 0]),
        ([81, 90, 81, 240], [255, 0, 0]),
        ([145, 54, 145, 34], [0, 255, 0]),
        ([41, 240, 41, 110], [0, 0, 255]),
    ];
    let mut src = Vec::new();
    for (quad, _) in &pairs {
        src.extend_from_slice(quad);
    }
    let mut out = uninit(10 * 3);
    yuyv_to_rgb(&src, 10, 1, 0, YuvRange::Limited, &mut out).unwrap();
    let rgb = to_bytes(&out);
    for (i, (_, want)) in pairs.iter().enumerate() {
        for k in 0..2 {
            let px = &rgb[(2 * i + k) * 3..(2 * i + k) * 3 + 3];
            assert!(near(px, want, 2), "pair {i} pixel {k}: {px:?} vs {want:?}");
        }
    }
}

#[test]
fn yuyv_full_range_and_per_pixel_luma() {
    // JFIF full-range red is Y 76, Cb 85, Cr 255; one pair with black and white luma
    // under neutral chroma shows each pixel keeps its own Y.
    let src = [76, 85, 76, 255, 0, 128, 255, 128];
    let mut out = uninit(4 * 3);
    yuyv_to_rgb(&src, 4, 1, 8, YuvRange::Full, &mut out).unwrap();
    let rgb = to_bytes(&out);
    assert!(near(&rgb[0..3], &[255, 0, 0], 2), "{rgb:?}");
    assert_eq!(&rgb[6..9], &[0, 0, 0]);
    assert_eq!(&rgb[9..12], &[255, 255, 255]);
}

#[test]
fn yuyv_honours_the_stride_and_rejects_bad_buffers() {
    // 2x2 frame, rows padded to 8 bytes with garbage that must not leak into the image.
    let src = [
        16, 128, 16, 128, 9, 9, 9, 9, // row 0: black, black, padding
        235, 128, 235, 128, 7, 7, 7, 7, // row 1: white, white, padding
    ];
    let mut out = uninit(2 * 2 * 3);
    yuyv_to_rgb(&src, 2, 2, 8, YuvRange::Limited, &mut out).unwrap();
    assert_eq!(
        to_bytes(&out),
        [0, 0, 0, 0, 0, 0, 255, 255, 255, 255, 255, 255]
    );

    let short = &src[..11];
    assert!(matches!(
        yuyv_to_rgb(short, 2, 2, 8, YuvRange::Limited, &mut out),
        Err(ConvertError::ShortInput { .. })
    ));
    assert!(matches!(
        yuyv_to_rgb(&src, 3, 2, 8, YuvRange::Limited, &mut out),
        Err(ConvertError::Geometry { .. })
    ));
    assert!(matches!(
        yuyv_to_rgb(&src, 2, 2, 3, YuvRange::Limited, &mut out),
        Err(ConvertError::ShortInput { .. })
    ));
    assert!(matches!(
        yuyv_to_rgb(&src, 2, 2, 8, YuvRange::Limited, &mut uninit(5)),
        Err(ConvertError::ShortOutput { got: 5, need: 12 })
    ));
    assert!(matches!(
        yuyv_to_rgb(&src, 0, 2, 8, YuvRange::Limited, &mut out),
        Err(ConvertError::Geometry { .. })
    ));
}

/// A 64x48 test card: 16x16 blocks of saturated and grey colours.
fn test_card() -> (u32, u32, Vec<u8>) {
    let colours: [[u8; 3]; 6] = [
        [255, 0, 0],
        [0, 255, 0],
        [0, 0, 255],
        [255, 255, 255],
        [30, 30, 30],
        [200, 160, 40],
    ];
    let (w, h) = (64u32, 48u32);
    let mut img = Vec::with_capacity((w * h * 3) as usize);
    for y in 0..h {
        for x in 0..w {
            let c = colours[((x / 16) + (y / 16) * 4) as usize % colours.len()];
            img.extend_from_slice(&c);
        }
    }
    (w, h, img)
}

fn encode(img: &[u8], w: u32, h: u32) -> Vec<u8> {
    let mut jpeg = Vec::new();
    let enc = jpeg_encoder::Encoder::new(&mut jpeg, 95);
    enc.encode(img, w as u16, h as u16, jpeg_encoder::ColorType::Rgb)
        .unwrap();
    jpeg
}

/// `jpeg` without its DHT segments (what many webcams send).
fn strip_huffman_tables(jpeg: &[u8]) -> Vec<u8> {
    let mut out = jpeg[..2].to_vec();
    let mut i = 2;
    while i + 4 <= jpeg.len() {
        let marker = jpeg[i + 1];
        if marker == 0xDA {
            out.extend_from_slice(&jpeg[i..]);
            break;
        }
        let len = usize::from(u16::from_be_bytes([jpeg[i + 2], jpeg[i + 3]]));
        if marker != 0xC4 {
            out.extend_from_slice(&jpeg[i..i + 2 + len]);
        }
        i += 2 + len;
    }
    out
}

#[test]
fn mjpg_decodes_to_the_encoded_picture_with_or_without_huffman_tables() {
    let (w, h, img) = test_card();
    let jpeg = encode(&img, w, h);
    assert!(!needs_default_huffman_tables(&jpeg));
    let mut dec = MjpgDecoder::default();
    let mut out = vec![0u8; img.len()];
    dec.decode_into(&jpeg, w, h, &mut out).unwrap();
    // Quality 95 with chroma subsampling: flat 16x16 blocks come back within a few
    // levels away from the block edges; check the block centres and the mean error.
    for by in 0..3u32 {
        for bx in 0..4u32 {
            let i = (((by * 16 + 8) * w + bx * 16 + 8) * 3) as usize;
            assert!(near(&out[i..i + 3], &img[i..i + 3], 6), "block {bx},{by}");
        }
    }
    let mean_err: f64 = out
        .iter()
        .zip(&img)
        .map(|(a, b)| f64::from(a.abs_diff(*b)))
        .sum::<f64>()
        / img.len() as f64;
    assert!(mean_err < 4.0, "mean error {mean_err}");

    // The same frame as a DHT-less webcam MJPEG decodes identically.
    let bare = strip_huffman_tables(&jpeg);
    assert!(bare.len() < jpeg.len());
    assert!(needs_default_huffman_tables(&bare));
    let mut out2 = vec![0u8; img.len()];
    dec.decode_into(&bare, w, h, &mut out2).unwrap();
    assert_eq!(out, out2);
}

#[test]
fn mjpg_errors_are_reported_not_panics() {
    let (w, h, img) = test_card();
    let jpeg = encode(&img, w, h);
    let mut dec = MjpgDecoder::default();
    let mut out = vec![0u8; img.len()];
    assert!(matches!(
        dec.decode_into(&jpeg, 640, 480, &mut vec![0u8; 640 * 480 * 3]),
        Err(ConvertError::JpegSize {
            got_w: 64,
            got_h: 48,
            ..
        })
    ));
    assert!(matches!(
        dec.decode_into(&jpeg, w, h, &mut out[..10]),
        Err(ConvertError::ShortOutput { .. })
    ));
    for bad in [
        &b"not a jpeg"[..],
        &[],
        &jpeg[..jpeg.len() / 3],
        &[0xFF, 0xD8, 0xFF],
    ] {
        // Truncated data may decode partially (grey fill) or fail; it must never panic.
        let _ = dec.decode_into(bad, w, h, &mut out);
    }
    assert!(dec.decode_into(b"not a jpeg", w, h, &mut out).is_err());
}
