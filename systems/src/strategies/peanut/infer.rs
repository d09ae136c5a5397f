//! The model's forward pass for one map without candle's graph: the same convolutions, the same
//! matrix products (gemm, with candle's operands, tiles and strides) and the same element-wise
//! steps as [`super::model::PeanutNet::logits`], so the logits are bit-identical (tested), at
//! a third of the time. Candle's CPU convolution gathers its patches element by element
//! through a generic stride walk and spreads every product over rayon; here the patches are
//! row copies and the product runs on the calling thread (an agent's decision already runs
//! in parallel with the others').

use candle_core::Tensor;

use super::input::{INPUT_CHANNELS, INPUT_SIDE, OUTPUT_CHANNELS};
use super::model::{LAYERS, Layer};

/// Output pixels per matrix product of a k × k convolution: candle's `TILE_SIZE`, kept so each
/// product has candle's shape (gemm's blocking, hence its sums, depends on the shape).
const TILE: usize = 512;

/// One layer's weights in the order candle's convolutions multiply them: rows = output
/// channels, columns = (kernel row, kernel column, input channel) for k × k, input channel
/// for 1 × 1.
#[derive(Clone, Debug)]
pub struct FlatLayer {
    weights: Vec<f32>,
    bias: Vec<f32>,
    inputs: usize,
    outputs: usize,
    kernel: usize,
    dilation: usize,
}

/// The network's weights flattened for [`logits`], in [`LAYERS`] order.
#[derive(Clone, Debug)]
pub struct FlatNet([FlatLayer; LAYERS.len()]);

impl FlatNet {
    /// Flattens (weight [out, in, k, k], bias [out]) per layer of [`LAYERS`], in order; an
    /// error when there are fewer pairs than layers.
    pub fn new(layers: &[(Tensor, Tensor)]) -> candle_core::Result<FlatNet> {
        let mut flat = Vec::with_capacity(LAYERS.len());
        for (l, (w, b)) in LAYERS.iter().zip(layers) {
            flat.push(flatten(l, &w.flatten_all()?.to_vec1()?, b.to_vec1()?));
        }
        let n = layers.len();
        let flat = flat.try_into().map_err(|_| {
            candle_core::Error::Msg(format!("{n} layers, the network has {}", LAYERS.len()))
        })?;
        Ok(FlatNet(flat))
    }
}

fn flatten(l: &Layer, w: &[f32], bias: Vec<f32>) -> FlatLayer {
    let k = l.kernel;
    let mut weights = Vec::with_capacity(w.len());
    for o in 0..l.outputs {
        for kh in 0..k {
            for kw in 0..k {
                for i in 0..l.inputs {
                    weights.push(w[((o * l.inputs + i) * k + kh) * k + kw]);
                }
            }
        }
    }
    FlatLayer {
        weights,
        bias,
        inputs: l.inputs,
        outputs: l.outputs,
        kernel: k,
        dilation: l.dilation,
    }
}

/// Logits [6 × 60 × 60] (goal-major, row-major) of one input of
/// [`super::input::input_channels`] (bytes, scaled to 0..1 as [`super::model::input_tensor`]).
pub fn logits(net: &FlatNet, input: &[u8]) -> Vec<f32> {
    let [enc1a, enc1b, enc2a, enc2b, lateral, dec1, head] = &net.0;
    let fine_side = INPUT_SIDE / 2;
    let x = space_to_depth(input);
    let fine = conv(enc1b, &conv(enc1a, &x, fine_side, true), fine_side, true);
    let pooled = max_pool(&fine, enc1b.outputs, fine_side);
    let coarse_side = fine_side / 2;
    let coarse = conv(
        enc2b,
        &conv(enc2a, &pooled, coarse_side, true),
        coarse_side,
        true,
    );
    let up = upsample(
        &conv(lateral, &coarse, coarse_side, false),
        lateral.outputs,
        coarse_side,
    );
    let sum: Vec<f32> = up.iter().zip(&fine).map(|(u, f)| u + f).collect();
    let y = conv(dec1, &sum, fine_side, true);
    depth_to_space(&conv(head, &y, fine_side, false), fine_side)
}

/// Input bytes [13, 60, 60] → [52, 30, 30] in 0..1: channel 4c + 2i + j holds pixel
/// (2y + i, 2x + j) of channel c (the model's space to depth).
fn space_to_depth(input: &[u8]) -> Vec<f32> {
    let (side, half) = (INPUT_SIDE, INPUT_SIDE / 2);
    let mut out = vec![0.0f32; INPUT_CHANNELS * side * side];
    for c in 0..INPUT_CHANNELS {
        for i in 0..2 {
            for j in 0..2 {
                let plane = &mut out[(4 * c + 2 * i + j) * half * half..][..half * half];
                for y in 0..half {
                    for x in 0..half {
                        let b = input[(c * side + 2 * y + i) * side + 2 * x + j];
                        plane[y * half + x] = b as f32 / 255.0;
                    }
                }
            }
        }
    }
    out
}

/// The inverse fold of the head's [24, 30, 30] into logits [6, 60, 60].
fn depth_to_space(x: &[f32], half: usize) -> Vec<f32> {
    let side = 2 * half;
    let mut out = vec![0.0f32; OUTPUT_CHANNELS * side * side];
    for g in 0..OUTPUT_CHANNELS {
        for i in 0..2 {
            for j in 0..2 {
                let plane = &x[(4 * g + 2 * i + j) * half * half..][..half * half];
                for y in 0..half {
                    for xx in 0..half {
                        out[(g * side + 2 * y + i) * side + 2 * xx + j] = plane[y * half + xx];
                    }
                }
            }
        }
    }
    out
}

/// One convolution of a square [inputs, side, side] map (stride 1, "same" padding), + bias,
/// then ReLU when `relu`: [outputs, side, side].
fn conv(l: &FlatLayer, x: &[f32], side: usize, relu: bool) -> Vec<f32> {
    let area = side * side;
    let mut out = vec![0.0f32; l.outputs * area];
    if l.kernel == 1 {
        // candle's 1 × 1 path: one product [out, in] × [in, area].
        let y = matmul(&l.weights, x, l.outputs, area, l.inputs);
        finish(l, &y, area, 0, area, relu, &mut out);
        return out;
    }
    let k = l.kernel;
    let rows = l.inputs * k * k;
    let pad = (l.dilation * (k / 2)) as isize;
    let mut col = Vec::new();
    for start in (0..area).step_by(TILE) {
        let n = TILE.min(area - start);
        // The patch matrix [(kh, kw, c), n]: each row a shifted copy of one input plane.
        col.resize(rows * n, 0.0f32);
        for kh in 0..k {
            for kw in 0..k {
                let (dy, dx) = (
                    (kh * l.dilation) as isize - pad,
                    (kw * l.dilation) as isize - pad,
                );
                for c in 0..l.inputs {
                    let row = &mut col[((kh * k + kw) * l.inputs + c) * n..][..n];
                    let plane = &x[c * area..][..area];
                    shifted_copy(plane, side, start, dy, dx, row);
                }
            }
        }
        let y = matmul(&l.weights, &col, l.outputs, n, rows);
        finish(l, &y, n, start, area, relu, &mut out);
    }
    out
}

/// Pixels `start..start + row.len()` of `plane` shifted by (dy, dx), 0 outside it.
fn shifted_copy(plane: &[f32], side: usize, start: usize, dy: isize, dx: isize, row: &mut [f32]) {
    let s = side as isize;
    row.fill(0.0);
    let mut t = 0;
    while t < row.len() {
        let p = start + t;
        let (y, x0) = (p / side, p % side);
        let run = (side - x0).min(row.len() - t);
        let sy = y as isize + dy;
        if (0..s).contains(&sy) {
            // Output columns x0..x0 + run read input columns x + dx inside 0..side.
            let lo = (-dx).max(x0 as isize).min(x0 as isize + run as isize);
            let hi = (s - dx).min(x0 as isize + run as isize).max(lo);
            let (lo, hi) = (lo as usize, hi as usize);
            let src = (sy as usize) * side;
            let sx = (lo as isize + dx) as usize;
            row[t + lo - x0..t + hi - x0].copy_from_slice(&plane[src + sx..src + sx + hi - lo]);
        }
        t += run;
    }
}

/// Writes product columns `0..n` (output pixels `start..start + n`) with the bias added and
/// ReLU (candle's `max(0)`) applied when `relu`.
fn finish(
    l: &FlatLayer,
    y: &[f32],
    n: usize,
    start: usize,
    area: usize,
    relu: bool,
    out: &mut [f32],
) {
    for (o, &b) in l.bias.iter().enumerate() {
        let dst = &mut out[o * area + start..][..n];
        for (d, &v) in dst.iter_mut().zip(&y[o * n..(o + 1) * n]) {
            let v = v + b;
            *d = if relu { v.max(0f32) } else { v };
        }
    }
}

/// [m, k] × [k, n], both row-major, as candle's CPU matmul calls gemm (operands, strides,
/// α = 0, β = 1), on this thread.
fn matmul(lhs: &[f32], rhs: &[f32], m: usize, n: usize, k: usize) -> Vec<f32> {
    assert!(lhs.len() >= m * k && rhs.len() >= k * n);
    let mut dst = vec![0.0f32; m * n];
    // SAFETY: the asserts above bound every read; dst holds m × n with row stride n.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            1,
            n as isize,
            false,
            lhs.as_ptr(),
            1,
            k as isize,
            rhs.as_ptr(),
            1,
            n as isize,
            0.0,
            1.0,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
    dst
}

/// 2 × 2 max pooling (stride 2) of [channels, side, side].
fn max_pool(x: &[f32], channels: usize, side: usize) -> Vec<f32> {
    let half = side / 2;
    let mut out = vec![0.0f32; channels * half * half];
    for c in 0..channels {
        let plane = &x[c * side * side..][..side * side];
        for y in 0..half {
            for xx in 0..half {
                let at = |i: usize, j: usize| plane[(2 * y + i) * side + 2 * xx + j];
                // candle keeps the first of its window and takes a later value when larger.
                let mut m = at(0, 0);
                for v in [at(0, 1), at(1, 0), at(1, 1)] {
                    if v > m {
                        m = v;
                    }
                }
                out[(c * half + y) * half + xx] = m;
            }
        }
    }
    out
}

/// Nearest-neighbour upsampling ×2 of [channels, side, side].
fn upsample(x: &[f32], channels: usize, side: usize) -> Vec<f32> {
    let big = 2 * side;
    let mut out = vec![0.0f32; channels * big * big];
    for c in 0..channels {
        for y in 0..big {
            for xx in 0..big {
                out[(c * big + y) * big + xx] = x[(c * side + y / 2) * side + xx / 2];
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::super::model::{EMBEDDED_PEANUT_MODEL, PeanutNet, input_tensor};
    use super::*;

    /// Inputs like the strategy's: sparse 0/255 channels and graded explored shares, plus
    /// uniform noise (every byte value, every pixel).
    fn inputs() -> Vec<Vec<u8>> {
        let n = INPUT_CHANNELS * INPUT_SIDE * INPUT_SIDE;
        let noise: Vec<u8> = (0..n).map(|k| ((k * 7919 + 13) % 256) as u8).collect();
        let sparse: Vec<u8> = (0..n)
            .map(|k| match (k / (INPUT_SIDE * INPUT_SIDE), (k * 31) % 97) {
                (1, r) => (r * 255 / 96) as u8,
                (_, r) if r < 9 => 255,
                _ => 0,
            })
            .collect();
        vec![noise, sparse, vec![0; n], vec![255; n]]
    }

    /// The fast path's logits equal candle's graph to the bit, for the shipped model and a
    /// freshly initialised one.
    #[test]
    fn logits_are_bit_identical_to_candles_graph() {
        let shipped = PeanutNet::from_bytes(EMBEDDED_PEANUT_MODEL).unwrap();
        let (fresh, _) = PeanutNet::init(11).unwrap();
        for net in [&shipped, &fresh] {
            let flat = FlatNet::new(net.weights()).unwrap();
            for input in inputs() {
                let graph = net
                    .logits(&input_tensor(&input, 1).unwrap())
                    .unwrap()
                    .flatten_all()
                    .unwrap()
                    .to_vec1::<f32>()
                    .unwrap();
                let fast = logits(&flat, &input);
                assert_eq!(graph.len(), fast.len());
                let differ = graph
                    .iter()
                    .zip(&fast)
                    .filter(|(a, b)| a.to_bits() != b.to_bits())
                    .count();
                assert_eq!(differ, 0, "{differ} of {} logits differ", fast.len());
            }
            // predict (fast path + sigmoid) against the graph's sigmoid.
            let input = &inputs()[0];
            let graph =
                candle_nn::ops::sigmoid(&net.logits(&input_tensor(input, 1).unwrap()).unwrap())
                    .unwrap()
                    .flatten_all()
                    .unwrap()
                    .to_vec1::<f32>()
                    .unwrap();
            let p = net.predict(input).unwrap();
            assert!(
                graph
                    .iter()
                    .zip(&p)
                    .all(|(a, b)| a.to_bits() == b.to_bits())
            );
        }
    }

    /// Row copies shifted past every edge match the pixel-by-pixel definition.
    #[test]
    fn shifted_copies_read_zero_outside_the_plane() {
        let side = 7;
        let plane: Vec<f32> = (0..side * side).map(|k| k as f32 + 1.0).collect();
        for (dy, dx) in [(-2, -2), (-1, 0), (0, 1), (2, 2), (0, 0), (1, -1)] {
            for (start, n) in [(0, 49), (5, 20), (13, 36)] {
                let mut row = vec![-1.0f32; n];
                shifted_copy(&plane, side, start, dy, dx, &mut row);
                for (t, &v) in row.iter().enumerate() {
                    let p = start + t;
                    let (y, x) = ((p / side) as isize + dy, (p % side) as isize + dx);
                    let want = if (0..side as isize).contains(&y) && (0..side as isize).contains(&x)
                    {
                        plane[y as usize * side + x as usize]
                    } else {
                        0.0
                    };
                    assert_eq!(v, want, "dy {dy} dx {dx} start {start} t {t}");
                }
            }
        }
    }
}
