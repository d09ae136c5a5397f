//! An OpenAI-compatible chat-completions backend (vLLM, llama.cpp server, Ollama, hosted APIs):
//! images as base64 PNG data URLs, the answer asked for as JSON with the query's schema in
//! `response_format` (`json_schema`) and a per-request timeout; timeouts, refused connections,
//! 429 and 5xx are retryable (the service retries, [`super::calling`]). The API key is read
//! from the environment variable the profile names and goes only into the `Authorization`
//! header.

use std::time::{Duration, Instant};

use base64::Engine;
use ferret_components::vlm::{VlmProfile, VlmRequest};
use serde_json::{Value, json};

use super::calling::AttemptError;
use super::prompts::Prompt;
use super::protocol;
use super::{RawReply, VlmBackend};

/// The HTTP backend.
pub struct OpenAiVlm {
    profile: VlmProfile,
    agent: ureq::Agent,
    api_key: Option<String>,
}

impl OpenAiVlm {
    /// A client for the profile's server; the key comes from `profile.api_key_env` (a local
    /// server may need none).
    pub fn new(profile: VlmProfile) -> Result<OpenAiVlm, String> {
        if !profile.base_url.starts_with("http://") && !profile.base_url.starts_with("https://") {
            return Err(format!(
                "VLM profile: base_url \"{}\" is not an http(s) URL",
                profile.base_url
            ));
        }
        if profile.timeout_s.is_nan() || profile.timeout_s <= 0.0 {
            return Err("VLM profile: timeout_s must be positive".into());
        }
        let agent = ureq::AgentBuilder::new()
            .timeout(Duration::from_secs_f64(profile.timeout_s))
            .build();
        let api_key = std::env::var(&profile.api_key_env)
            .ok()
            .filter(|k| !k.is_empty());
        Ok(OpenAiVlm {
            profile,
            agent,
            api_key,
        })
    }

    /// The request body of a query.
    pub fn body(&self, request: &VlmRequest, prompt: &Prompt) -> Value {
        let mut content = vec![json!({"type": "text", "text": prompt.user})];
        for (w, h, rgb) in protocol::images(&request.query) {
            content.push(json!({"type": "image_url",
                "image_url": {"url": format!("data:image/png;base64,{}", png_base64(w, h, rgb))}}));
        }
        json!({
            "model": self.profile.model,
            "messages": [
                {"role": "system", "content": prompt.system},
                {"role": "user", "content": content},
            ],
            "temperature": self.profile.temperature,
            "max_tokens": self.profile.max_tokens,
            "response_format": {"type": "json_schema", "json_schema": {
                "name": protocol::kind(&request.query), "strict": true,
                "schema": protocol::schema(&request.query).to_json()}},
        })
    }

    /// One POST.
    fn post(&self, body: &str) -> Result<Value, AttemptError> {
        let failed = |retryable, message| AttemptError { retryable, message };
        let url = format!(
            "{}/chat/completions",
            self.profile.base_url.trim_end_matches('/')
        );
        let mut req = self
            .agent
            .post(&url)
            .set("Content-Type", "application/json");
        if let Some(key) = &self.api_key {
            req = req.set("Authorization", &format!("Bearer {key}"));
        }
        match req.send_string(body) {
            Ok(resp) => {
                let text = resp
                    .into_string()
                    .map_err(|e| failed(true, format!("reading the response: {e}")))?;
                serde_json::from_str(&text)
                    .map_err(|e| failed(false, format!("invalid: the response is not JSON ({e})")))
            }
            Err(ureq::Error::Status(code, _)) => {
                Err(failed(code == 429 || code >= 500, format!("HTTP {code}")))
            }
            Err(ureq::Error::Transport(t)) => Err(failed(true, format!("transport: {t}"))),
        }
    }
}

impl VlmBackend for OpenAiVlm {
    fn name(&self) -> &str {
        "openai"
    }

    fn model(&self) -> &str {
        &self.profile.model
    }

    fn blocking(&self) -> bool {
        true
    }

    fn key_extra(&self, _request: &VlmRequest) -> Vec<u8> {
        // Sampling settings change answers; the server URL does not name the model.
        let mut out = self.profile.temperature.to_le_bytes().to_vec();
        out.extend(self.profile.max_tokens.to_le_bytes());
        out
    }

    fn attempt(&self, request: &VlmRequest, prompt: &Prompt) -> Result<RawReply, AttemptError> {
        let body = self.body(request, prompt).to_string();
        let started = Instant::now();
        let response = self.post(&body)?;
        let text = response["choices"][0]["message"]["content"]
            .as_str()
            .ok_or_else(|| {
                AttemptError::fatal("invalid: no choices[0].message.content in the response")
            })?;
        Ok(RawReply {
            json: text.to_string(),
            latency_s: started.elapsed().as_secs_f64(),
            tokens_in: response["usage"]["prompt_tokens"].as_u64().unwrap_or(0) as u32,
            tokens_out: response["usage"]["completion_tokens"].as_u64().unwrap_or(0) as u32,
        })
    }
}

/// A picture as base64 PNG.
pub fn png_base64(width: u32, height: u32, rgb: &[u8]) -> String {
    let mut png = Vec::new();
    let encoder = image::codecs::png::PngEncoder::new(&mut png);
    use image::ImageEncoder;
    if encoder
        .write_image(rgb, width, height, image::ExtendedColorType::Rgb8)
        .is_err()
    {
        return String::new();
    }
    base64::engine::general_purpose::STANDARD.encode(png)
}
