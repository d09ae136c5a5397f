//! PEANUT's learned prediction model (candle on the CPU): a small U-Net from the map input of
//! [`super::input`] to per-pixel logits of "a goal cell of category k lies here".
//!
//! Why a U-Net and not PEANUT's PSPNet: the output is a dense map where both local evidence (a
//! chair seen beside a table) and room-scale context matter, and the inference budget is
//! 1 ms per agent-step on one core (~10 ms per choice). A U-Net keeps the 40 cm detail through
//! its skip while its coarse level sees the room; PSP's pyramid pooling needs a deep backbone
//! that does not fit the budget. The input is folded 2 × 2 into channels first (space to
//! depth): candle's convolutions are 4–8× faster per FLOP at 24–64 channels than at 8.
//! Training runs candle's graph ([`PeanutNet::logits`]); predictions run [`super::infer`],
//! the same arithmetic without the graph.

use std::collections::HashMap;
use std::path::Path;
use std::sync::{Arc, Mutex, OnceLock};

use candle_core::{DType, Device, Tensor, Var};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::infer::{self, FlatNet};
use super::input::{INPUT_CHANNELS, INPUT_SIDE, OUTPUT_CHANNELS};

/// The shipped model, trained by `ferret train peanut` (card: `config/models/peanut.ron`).
pub const EMBEDDED_PEANUT_MODEL: &[u8] =
    include_bytes!("../../../../config/models/peanut.safetensors");
/// The shipped model's path, as messages name it.
pub const EMBEDDED_PEANUT_MODEL_PATH: &str = "config/models/peanut.safetensors";

/// One convolution: name, input and output channels, kernel side, dilation.
pub(super) struct Layer {
    pub(super) name: &'static str,
    pub(super) inputs: usize,
    pub(super) outputs: usize,
    pub(super) kernel: usize,
    pub(super) dilation: usize,
}

const fn layer(name: &'static str, i: usize, o: usize, k: usize, d: usize) -> Layer {
    Layer {
        name,
        inputs: i,
        outputs: o,
        kernel: k,
        dilation: d,
    }
}

/// Width of the fine level (channels); 24 is where candle's convolutions run fastest per FLOP
/// on this machine (measured: 1.5× faster than 32 for the whole net).
const FINE: usize = 24;
/// Width of the coarse level (channels).
const COARSE: usize = 64;

/// The layers, in forward order: encoder at 80 cm (after space to depth) and 1.6 m, a lateral
/// 1 × 1 back to the fine width, a decoder convolution, a head that unfolds to 40 cm.
pub(super) const LAYERS: [Layer; 7] = [
    layer("enc1a", INPUT_CHANNELS * 4, FINE, 3, 1),
    layer("enc1b", FINE, FINE, 3, 1),
    layer("enc2a", FINE, COARSE, 3, 1),
    layer("enc2b", COARSE, COARSE, 3, 2),
    layer("lateral", COARSE, FINE, 1, 1),
    layer("dec1", FINE, FINE, 3, 1),
    layer("head", FINE, OUTPUT_CHANNELS * 4, 1, 1),
];

/// The network's weights: (weight [out, in, k, k], bias [out]) per layer of [`LAYERS`].
#[derive(Clone, Debug)]
pub struct PeanutNet {
    layers: Vec<(Tensor, Tensor)>,
    /// The weights flattened for [`infer::logits`] once, for a net read from a file (whose
    /// weights never change); a net being trained flattens them at each prediction.
    frozen: Option<Arc<FlatNet>>,
}

impl PeanutNet {
    /// Fresh weights (PyTorch's default Kaiming-uniform bound 1/√fan_in) from `seed`, with
    /// the variables training updates (weights and biases in layer order).
    pub fn init(seed: u64) -> candle_core::Result<(PeanutNet, Vec<Var>)> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut vars = Vec::new();
        let mut layers = Vec::new();
        for l in &LAYERS {
            let fan_in = l.inputs * l.kernel * l.kernel;
            let bound = 1.0 / (fan_in as f32).sqrt();
            let mut uniform = |n: usize| -> Vec<f32> {
                (0..n).map(|_| rng.random_range(-bound..bound)).collect()
            };
            let w = Var::from_vec(
                uniform(l.outputs * fan_in),
                (l.outputs, l.inputs, l.kernel, l.kernel),
                &Device::Cpu,
            )?;
            let b = Var::from_vec(uniform(l.outputs), l.outputs, &Device::Cpu)?;
            layers.push((w.as_tensor().clone(), b.as_tensor().clone()));
            vars.push(w);
            vars.push(b);
        }
        Ok((
            PeanutNet {
                layers,
                frozen: None,
            },
            vars,
        ))
    }

    /// The (weight, bias) tensors per layer of [`LAYERS`].
    #[cfg(test)]
    pub(super) fn weights(&self) -> &[(Tensor, Tensor)] {
        &self.layers
    }

    /// The variables' names in [`PeanutNet::init`]'s order.
    pub fn variable_names() -> Vec<String> {
        LAYERS
            .iter()
            .flat_map(|l| [format!("{}.weight", l.name), format!("{}.bias", l.name)])
            .collect()
    }

    /// The weights by name (`enc1a.weight`, `enc1a.bias`, …), as saved.
    pub fn tensors(&self) -> HashMap<String, Tensor> {
        let mut out = HashMap::new();
        for (l, (w, b)) in LAYERS.iter().zip(&self.layers) {
            out.insert(format!("{}.weight", l.name), w.clone());
            out.insert(format!("{}.bias", l.name), b.clone());
        }
        out
    }

    /// Weights from named tensors; a missing or misshapen one is an error naming it.
    pub fn from_tensors(tensors: &HashMap<String, Tensor>) -> Result<PeanutNet, String> {
        let mut layers = Vec::new();
        for l in &LAYERS {
            let get = |part: &str, shape: &[usize]| -> Result<Tensor, String> {
                let name = format!("{}.{part}", l.name);
                let t = tensors
                    .get(&name)
                    .ok_or_else(|| format!("tensor {name} is missing"))?;
                if t.dims() != shape || t.dtype() != DType::F32 {
                    return Err(format!(
                        "tensor {name} is {:?} {:?}, expected F32 {shape:?}",
                        t.dtype(),
                        t.dims()
                    ));
                }
                Ok(t.clone())
            };
            layers.push((
                get("weight", &[l.outputs, l.inputs, l.kernel, l.kernel])?,
                get("bias", &[l.outputs])?,
            ));
        }
        let frozen = FlatNet::new(&layers).map_err(|e| e.to_string())?;
        Ok(PeanutNet {
            layers,
            frozen: Some(Arc::new(frozen)),
        })
    }

    /// Reads a safetensors file written by [`PeanutNet::save`].
    pub fn load(path: &Path) -> Result<PeanutNet, String> {
        let bytes = std::fs::read(path).map_err(|e| format!("model {}: {e}", path.display()))?;
        Self::from_bytes(&bytes).map_err(|e| format!("model {}: {e}", path.display()))
    }

    /// Reads safetensors bytes.
    pub fn from_bytes(bytes: &[u8]) -> Result<PeanutNet, String> {
        let tensors = candle_core::safetensors::load_buffer(bytes, &Device::Cpu)
            .map_err(|e| format!("not a safetensors file: {e}"))?;
        Self::from_tensors(&tensors)
    }

    /// Writes the weights as safetensors.
    pub fn save(&self, path: &Path) -> Result<(), String> {
        candle_core::safetensors::save(&self.tensors(), path)
            .map_err(|e| format!("{}: {e}", path.display()))
    }

    /// Logits [B, 6, 60, 60] of inputs [B, 13, 60, 60] scaled to 0..1.
    pub fn logits(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        let conv = |i: usize, x: &Tensor| -> candle_core::Result<Tensor> {
            let (w, b) = &self.layers[i];
            let l = &LAYERS[i];
            let pad = l.dilation * (l.kernel / 2);
            x.conv2d(w, pad, 1, l.dilation, 1)?
                .broadcast_add(&b.reshape((1, l.outputs, 1, 1))?)
        };
        let fine = conv(1, &conv(0, &space_to_depth(x)?)?.relu()?)?.relu()?;
        let coarse = conv(3, &conv(2, &fine.max_pool2d(2)?)?.relu()?)?.relu()?;
        let (_, _, h, w) = fine.dims4()?;
        let up = conv(4, &coarse)?.upsample_nearest2d(h, w)?;
        let y = conv(5, &(up + fine)?)?.relu()?;
        depth_to_space(&conv(6, &y)?)
    }

    /// Probabilities [6 × 60 × 60] (goal-major, row-major) of one input of
    /// [`super::input::input_channels`].
    pub fn predict(&self, input: &[u8]) -> Result<Vec<f32>, String> {
        self.predict_batch(input, 1)
    }

    /// Probabilities [B × 6 × 60 × 60] of `batch` inputs, concatenated: [`infer::logits`]
    /// per input (bit-identical to [`PeanutNet::logits`]), then candle's sigmoid.
    pub fn predict_batch(&self, inputs: &[u8], batch: usize) -> Result<Vec<f32>, String> {
        let one = INPUT_CHANNELS * INPUT_SIDE * INPUT_SIDE;
        if inputs.len() != batch * one {
            return Err(format!(
                "{} input bytes for a batch of {batch}, expected {}",
                inputs.len(),
                batch * one
            ));
        }
        let flat = match &self.frozen {
            Some(f) => f.clone(),
            None => Arc::new(FlatNet::new(&self.layers).map_err(|e| e.to_string())?),
        };
        let logits: Vec<f32> = inputs
            .chunks(one)
            .flat_map(|input| infer::logits(&flat, input))
            .collect();
        let n = logits.len();
        Tensor::from_vec(logits, n, &Device::Cpu)
            .and_then(|t| candle_nn::ops::sigmoid(&t)?.to_vec1::<f32>())
            .map_err(|e| e.to_string())
    }
}

/// `batch` inputs of [`super::input::input_channels`] (concatenated) as a [B, 13, 60, 60]
/// tensor in 0..1.
pub fn input_tensor(bytes: &[u8], batch: usize) -> candle_core::Result<Tensor> {
    let x: Vec<f32> = bytes.iter().map(|&b| b as f32 / 255.0).collect();
    Tensor::from_vec(
        x,
        (batch, INPUT_CHANNELS, INPUT_SIDE, INPUT_SIDE),
        &Device::Cpu,
    )
}

/// [B, C, H, W] → [B, 4C, H/2, W/2]: each 2 × 2 block's pixels become channels.
fn space_to_depth(x: &Tensor) -> candle_core::Result<Tensor> {
    let (b, c, h, w) = x.dims4()?;
    x.reshape((b, c, h / 2, 2, w / 2, 2))?
        .permute((0, 1, 3, 5, 2, 4))?
        .contiguous()?
        .reshape((b, c * 4, h / 2, w / 2))
}

/// The inverse of [`space_to_depth`].
fn depth_to_space(x: &Tensor) -> candle_core::Result<Tensor> {
    let (b, c4, h, w) = x.dims4()?;
    x.reshape((b, c4 / 4, 2, 2, h, w))?
        .permute((0, 1, 4, 2, 5, 3))?
        .contiguous()?
        .reshape((b, c4 / 4, h * 2, w * 2))
}

/// The model a `model` parameter names (`None`: the shipped one), loaded once per process.
pub fn load_model(path: Option<&str>) -> Result<Arc<PeanutNet>, String> {
    static LOADED: OnceLock<Mutex<HashMap<String, Arc<PeanutNet>>>> = OnceLock::new();
    let key = path.unwrap_or(EMBEDDED_PEANUT_MODEL_PATH).to_string();
    let mut loaded = LOADED
        .get_or_init(Default::default)
        .lock()
        .map_err(|_| "model cache")?;
    if let Some(net) = loaded.get(&key) {
        return Ok(net.clone());
    }
    let net = Arc::new(match path {
        None => PeanutNet::from_bytes(EMBEDDED_PEANUT_MODEL)
            .map_err(|e| format!("model {EMBEDDED_PEANUT_MODEL_PATH}: {e}"))?,
        Some(p) => PeanutNet::load(Path::new(p))?,
    });
    loaded.insert(key, net.clone());
    Ok(net)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn space_to_depth_round_trips() {
        let x = Tensor::arange(0f32, 2.0 * 3.0 * 4.0 * 6.0, &Device::Cpu)
            .unwrap()
            .reshape((2, 3, 4, 6))
            .unwrap();
        let folded = space_to_depth(&x).unwrap();
        assert_eq!(folded.dims(), &[2, 12, 2, 3]);
        // Channel 4c + 2i + j holds pixel (2y + i, 2x + j) of channel c.
        let v = folded
            .get(0)
            .unwrap()
            .get(4 + 2 + 1)
            .unwrap()
            .get(1)
            .unwrap()
            .get(2)
            .unwrap();
        assert_eq!(v.to_scalar::<f32>().unwrap(), (24 + 3 * 6 + 5) as f32);
        let back = depth_to_space(&folded).unwrap();
        assert_eq!(
            back.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
            x.flatten_all().unwrap().to_vec1::<f32>().unwrap()
        );
    }

    /// Saved and loaded weights give bit-identical predictions.
    #[test]
    fn save_and_load_predict_identically() {
        let (net, _) = PeanutNet::init(3).unwrap();
        let input: Vec<u8> = (0..INPUT_CHANNELS * INPUT_SIDE * INPUT_SIDE)
            .map(|k| ((k * 7919) % 256) as u8)
            .collect();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.safetensors");
        net.save(&path).unwrap();
        let loaded = PeanutNet::load(&path).unwrap();
        let (a, b) = (
            net.predict(&input).unwrap(),
            loaded.predict(&input).unwrap(),
        );
        assert_eq!(a.len(), OUTPUT_CHANNELS * INPUT_SIDE * INPUT_SIDE);
        assert!(a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()));
        // A file with a layer missing names the tensor.
        let mut tensors = net.tensors();
        tensors.remove("dec1.bias");
        let err = PeanutNet::from_tensors(&tensors).unwrap_err();
        assert!(err.contains("dec1.bias"), "{err}");
    }
}
