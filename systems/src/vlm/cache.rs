//! A content-addressed on-disk cache of model answers: the key is the SHA-256 of the backend,
//! the model, the prompt text, the image bytes and whatever else the backend's answer depends
//! on; the value is the raw answer with its latency and tokens, so a rerun reports the same
//! figures without calling the backend.

use std::path::{Path, PathBuf};

use ferret_components::vlm::VlmRequest;
use serde_json::json;
use sha2::{Digest, Sha256};

use super::prompts::Prompt;
use super::protocol;
use super::{RawReply, VlmBackend};

/// The cache key of a request (hex SHA-256).
pub fn key(backend: &dyn VlmBackend, request: &VlmRequest, prompt: &Prompt) -> String {
    let mut h = Sha256::new();
    let mut part = |bytes: &[u8]| {
        h.update((bytes.len() as u64).to_le_bytes());
        h.update(bytes);
    };
    part(backend.name().as_bytes());
    part(backend.model().as_bytes());
    part(protocol::kind(&request.query).as_bytes());
    part(prompt.system.as_bytes());
    part(prompt.user.as_bytes());
    for (w, hgt, rgb) in protocol::images(&request.query) {
        part(&w.to_le_bytes());
        part(&hgt.to_le_bytes());
        part(rgb);
    }
    part(&backend.key_extra(request));
    h.finalize().iter().map(|b| format!("{b:02x}")).collect()
}

/// The cache folder.
#[derive(Clone, Debug)]
pub struct VlmCache {
    dir: PathBuf,
}

impl VlmCache {
    /// A cache in `dir` (created on first write).
    pub fn new(dir: PathBuf) -> VlmCache {
        VlmCache { dir }
    }

    fn path(&self, key: &str) -> PathBuf {
        self.dir.join(&key[..2]).join(format!("{key}.json"))
    }

    /// The stored answer of a key; an unreadable entry counts as a miss.
    pub fn get(&self, key: &str) -> Option<RawReply> {
        let text = std::fs::read_to_string(self.path(key)).ok()?;
        let v: serde_json::Value = serde_json::from_str(&text).ok()?;
        Some(RawReply {
            json: v["answer"].as_str()?.to_string(),
            latency_s: v["latency_s"].as_f64()?,
            tokens_in: v["tokens_in"].as_u64()? as u32,
            tokens_out: v["tokens_out"].as_u64()? as u32,
        })
    }

    /// Stores an answer (written to a temporary file, then renamed into place).
    pub fn put(&self, key: &str, raw: &RawReply) -> Result<(), String> {
        let path = self.path(key);
        let dir = path.parent().unwrap_or(Path::new("."));
        std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        let text = json!({"answer": raw.json, "latency_s": raw.latency_s,
                          "tokens_in": raw.tokens_in, "tokens_out": raw.tokens_out})
        .to_string();
        let tmp = path.with_extension(format!("tmp{}", std::process::id()));
        std::fs::write(&tmp, text).map_err(|e| format!("{}: {e}", tmp.display()))?;
        std::fs::rename(&tmp, &path).map_err(|e| format!("{}: {e}", path.display()))
    }
}
