//! Backend profiles (`config/vlm/*.ron`).

use ferret_scenes::limits;
use serde::{Deserialize, Serialize};

/// Which backend answers, and how (`config/vlm/*.ron`). One profile holds the settings of
/// both kinds; each reads its own.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VlmProfile {
    /// `"simulated"` or `"openai"`.
    pub backend: String,
    /// Model name (sent to the server; part of the cache key).
    pub model: String,
    /// Simulated: probability a "yes" that should be is answered "no" (docs/METHODS.md §3).
    #[serde(deserialize_with = "limits::probability")]
    pub verify_fnr: f32,
    /// Simulated: probability a "no" that should be is answered "yes".
    #[serde(deserialize_with = "limits::probability")]
    pub verify_fpr: f32,
    /// Simulated: standard deviation of the noise added to scores.
    #[serde(deserialize_with = "limits::spread")]
    pub score_noise: f32,
    /// Simulated: probability that a score query answers as if the target were in view.
    #[serde(deserialize_with = "limits::probability")]
    pub hallucination_rate: f32,
    /// Simulated: latency reported per call (s; PEANUT-LLM: one GPT-4o call ≈ 2.6 s).
    #[serde(deserialize_with = "limits::seconds_or_zero")]
    pub latency_s: f64,
    /// Simulated: prompt tokens per call without images.
    #[serde(deserialize_with = "limits::tokens")]
    pub tokens_text: u32,
    /// Simulated: prompt tokens per attached image (GPT-4o's 512 × 512 tile count for a
    /// 640 × 480 picture: 85 + 4 × 170).
    #[serde(deserialize_with = "limits::tokens")]
    pub tokens_per_image: u32,
    /// Simulated: completion tokens per call.
    #[serde(deserialize_with = "limits::tokens")]
    pub tokens_out: u32,
    /// OpenAI: base URL up to `/v1`.
    pub base_url: String,
    /// OpenAI: the environment variable holding the API key (never written anywhere).
    pub api_key_env: String,
    /// OpenAI: requests in flight at most.
    #[serde(deserialize_with = "limits::workers")]
    pub max_concurrency: usize,
    /// OpenAI: per-request timeout (s).
    #[serde(deserialize_with = "limits::seconds")]
    pub timeout_s: f64,
    /// OpenAI: retries after a timeout, a 429 or a 5xx.
    #[serde(deserialize_with = "limits::retries")]
    pub retries: u32,
    /// OpenAI: first backoff (s), doubled on every retry.
    #[serde(deserialize_with = "limits::seconds_or_zero")]
    pub backoff_s: f64,
    /// OpenAI: sampling temperature.
    #[serde(deserialize_with = "limits::temperature")]
    pub temperature: f32,
    /// Calls failed in a row after which the run stops calling the backend and every further
    /// question fails at once (0: never give up).
    #[serde(deserialize_with = "limits::attempts_or_zero")]
    pub circuit_breaker_failures: u32,
    /// OpenAI: completion token cap.
    #[serde(deserialize_with = "limits::tokens")]
    pub max_tokens: u32,
}

impl Default for VlmProfile {
    fn default() -> Self {
        VlmProfile {
            backend: "simulated".into(),
            model: "ferret-simulated-1".into(),
            verify_fnr: 0.05,
            verify_fpr: 0.10,
            score_noise: 0.05,
            hallucination_rate: 0.02,
            latency_s: 2.6,
            tokens_text: 120,
            tokens_per_image: 765,
            tokens_out: 30,
            base_url: "http://localhost:8000/v1".into(),
            api_key_env: "OPENAI_API_KEY".into(),
            max_concurrency: 4,
            timeout_s: 60.0,
            retries: 3,
            backoff_s: 1.0,
            temperature: 0.0,
            max_tokens: 512,
            circuit_breaker_failures: 5,
        }
    }
}

/// Profiles shipped inside the binary (`config/vlm/`).
pub const EMBEDDED_VLM_PROFILES: [(&str, &str); 2] = [
    (
        "simulated",
        include_str!("../../../config/vlm/simulated.ron"),
    ),
    ("openai", include_str!("../../../config/vlm/openai.ron")),
];

impl VlmProfile {
    /// An embedded profile by name.
    pub fn builtin(name: &str) -> Option<VlmProfile> {
        let (_, text) = EMBEDDED_VLM_PROFILES.iter().find(|(n, _)| *n == name)?;
        ron::from_str(text).ok()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_profiles_parse() {
        assert_eq!(
            VlmProfile::builtin("simulated").unwrap().backend,
            "simulated"
        );
        assert_eq!(VlmProfile::builtin("openai").unwrap().backend, "openai");
    }
}
