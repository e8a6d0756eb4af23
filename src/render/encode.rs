//! Frames → an animated GIF through the `gif` crate (the image-rs project's
//! encoder, pure Rust).
//!
//! Pictures of at most 255 colours (the testbeds; an Atari screen, whose
//! NTSC palette has 128) get one exact global palette, and every frame after
//! the first draws only the pixels that changed (the rest transparent, kept
//! from the frame before): lossless, and a still background costs almost
//! nothing. Richer pictures (MuJoCo's shaded scenes) are quantized frame by
//! frame with the crate's NeuQuant.

use super::frame::Frame;
use std::collections::HashMap;
use std::io::Write;

/// Writes `frames` (all of one size) as a looping GIF, `delay_cs`
/// hundredths of a second each.
pub fn gif<W: Write>(out: W, frames: &[Frame], delay_cs: u16) -> Result<(), String> {
    let first = frames.first().ok_or("no frame to write")?;
    let (w, h) = (dim(first.width)?, dim(first.height)?);
    if let Some(k) = frames
        .iter()
        .position(|f| (f.width, f.height) != (first.width, first.height))
    {
        return Err(format!(
            "frame {k} is {}×{}, the first is {}×{}",
            frames[k].width, frames[k].height, first.width, first.height
        ));
    }
    let err = |e: gif::EncodingError| format!("cannot encode the GIF: {e}");
    match exact_palette(frames) {
        Some((palette, index)) => {
            let mut enc = gif::Encoder::new(out, w, h, &palette).map_err(err)?;
            enc.set_repeat(gif::Repeat::Infinite).map_err(err)?;
            let transparent = (palette.len() / 3) as u8;
            let mut prev: Option<&Frame> = None;
            for f in frames {
                let pixels = indexed(f, prev, &index, transparent);
                let mut g =
                    gif::Frame::from_indexed_pixels(w, h, pixels, prev.map(|_| transparent));
                g.delay = delay_cs;
                g.dispose = gif::DisposalMethod::Keep;
                enc.write_frame(&g).map_err(err)?;
                prev = Some(f);
            }
        }
        None => {
            let mut enc = gif::Encoder::new(out, w, h, &[]).map_err(err)?;
            enc.set_repeat(gif::Repeat::Infinite).map_err(err)?;
            for f in frames {
                let mut g = gif::Frame::from_rgb_speed(w, h, &f.rgb, 10);
                g.delay = delay_cs;
                enc.write_frame(&g).map_err(err)?;
            }
        }
    }
    Ok(())
}

fn dim(n: usize) -> Result<u16, String> {
    u16::try_from(n)
        .ok()
        .filter(|&d| d > 0)
        .ok_or_else(|| format!("a frame side of {n} pixels does not fit a GIF (1 to 65535)"))
}

/// Type of the colour → palette index map.
type Index = HashMap<[u8; 3], u8>;

/// The colours of all frames in order of first appearance, when there are
/// at most 255 (one index stays free for "unchanged"), with the map from
/// colour to index.
fn exact_palette(frames: &[Frame]) -> Option<(Vec<u8>, Index)> {
    let mut index = Index::new();
    let mut palette = Vec::new();
    // Pictures come in runs of one colour: look each run up once.
    let mut last = None;
    for f in frames {
        for px in f.rgb.chunks_exact(3) {
            let c = [px[0], px[1], px[2]];
            if last == Some(c) {
                continue;
            }
            last = Some(c);
            if !index.contains_key(&c) {
                if index.len() == 255 {
                    return None;
                }
                index.insert(c, index.len() as u8);
                palette.extend_from_slice(&c);
            }
        }
    }
    // The transparent index is the entry right after the colours (the
    // encoder pads the table to a power of two).
    palette.extend_from_slice(&[0, 0, 0]);
    Some((palette, index))
}

/// `f` as palette indices; a pixel equal to `prev`'s is `transparent`.
fn indexed(f: &Frame, prev: Option<&Frame>, index: &Index, transparent: u8) -> Vec<u8> {
    let mut last = ([0u8; 3], index.get(&[0, 0, 0]).copied().unwrap_or(0));
    let mut lookup = |c: &[u8]| {
        let c = [c[0], c[1], c[2]];
        if c != last.0 {
            // Every colour is in the palette: it was built from these frames.
            last = (c, index.get(&c).copied().unwrap_or(transparent));
        }
        last.1
    };
    let px = f.rgb.chunks_exact(3);
    match prev {
        None => px.map(lookup).collect(),
        Some(p) => px
            .zip(p.rgb.chunks_exact(3))
            .map(|(c, q)| if c == q { transparent } else { lookup(c) })
            .collect(),
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// Decodes a GIF back to full RGB frames with the same crate's decoder.
    pub(crate) fn decode(bytes: &[u8]) -> Vec<Frame> {
        let mut opts = gif::DecodeOptions::new();
        opts.set_color_output(gif::ColorOutput::RGBA);
        let mut dec = opts.read_info(bytes).expect("a GIF");
        let (w, h) = (dec.width() as usize, dec.height() as usize);
        let mut canvas = vec![0u8; w * h * 4];
        let mut out = Vec::new();
        while let Some(fr) = dec.read_next_frame().expect("a frame") {
            let (fx, fy) = (fr.left as usize, fr.top as usize);
            for y in 0..fr.height as usize {
                for x in 0..fr.width as usize {
                    let s = 4 * (y * fr.width as usize + x);
                    if fr.buffer[s + 3] != 0 {
                        let d = 4 * ((y + fy) * w + x + fx);
                        canvas[d..d + 4].copy_from_slice(&fr.buffer[s..s + 4]);
                    }
                }
            }
            let rgb = canvas
                .chunks_exact(4)
                .flat_map(|p| [p[0], p[1], p[2]])
                .collect();
            out.push(Frame {
                width: w,
                height: h,
                rgb,
            });
        }
        out
    }

    #[test]
    fn few_colours_round_trip_exactly() {
        let mut a = Frame::new(7, 5, [1, 2, 3]);
        a.rect(1.0, 1.0, 2.0, 2.0, [200, 0, 0]);
        let mut b = a.clone();
        b.rect(4.0, 2.0, 2.0, 2.0, [0, 200, 0]);
        let mut bytes = Vec::new();
        gif(&mut bytes, &[a.clone(), b.clone(), a.clone()], 5).expect("encodes");
        assert_eq!(decode(&bytes), vec![a.clone(), b, a]);
    }

    #[test]
    fn many_colours_are_quantized_and_sizes_must_agree() {
        let mut f = Frame::new(32, 32, [0, 0, 0]);
        for (i, p) in f.rgb.chunks_exact_mut(3).enumerate() {
            p.copy_from_slice(&[(i % 256) as u8, (i / 4 % 256) as u8, 77]);
        }
        let mut bytes = Vec::new();
        gif(&mut bytes, &[f.clone()], 5).expect("encodes");
        let back = decode(&bytes);
        assert_eq!((back.len(), back[0].width, back[0].height), (1, 32, 32));
        let small = Frame::new(8, 8, [0, 0, 0]);
        let e = gif(Vec::new(), &[f, small], 5).unwrap_err();
        assert!(e.contains("frame 1 is 8×8, the first is 32×32"), "{e}");
        assert!(gif(Vec::new(), &[], 5).is_err());
    }
}
