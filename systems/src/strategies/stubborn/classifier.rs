//! Stubborn's candidate classifier: one multinomial Naive Bayes per target category on the five
//! candidate features (Luo et al. 2022, §5), fitted with linfa from a model file's samples.

use std::collections::BTreeMap;

use ferret_components::stubborn::{CandidateFeatures, StubbornModelFile, StubbornSample};
use ferret_scenes::Category;
use linfa::prelude::*;
use linfa_bayes::MultinomialNb;
use ndarray::{Array1, Array2};

/// Fitted classifiers, one per target category with samples.
#[derive(Debug, Clone)]
pub struct StubbornClassifier {
    models: BTreeMap<Category, MultinomialNb<f64, bool>>,
}

impl StubbornClassifier {
    /// Fits one multinomial Naive Bayes per category of the file.
    pub fn fit(file: &StubbornModelFile) -> Result<StubbornClassifier, String> {
        let mut by: BTreeMap<Category, Vec<&StubbornSample>> = BTreeMap::new();
        for s in &file.samples {
            by.entry(s.category).or_default().push(s);
        }
        let mut models = BTreeMap::new();
        for (category, samples) in by {
            let x = Array2::from_shape_fn((samples.len(), 5), |(i, j)| samples[i].features.0[j]);
            let y = Array1::from_iter(samples.iter().map(|s| s.label));
            let data = Dataset::new(x, y);
            let model = MultinomialNb::params()
                .alpha(file.alpha)
                .fit(&data)
                .map_err(|e| format!("stubborn classifier for {category:?}: {e}"))?;
            models.insert(category, model);
        }
        Ok(StubbornClassifier { models })
    }

    /// Categories with a classifier.
    pub fn categories(&self) -> impl Iterator<Item = Category> + '_ {
        self.models.keys().copied()
    }

    /// Whether the category's classifier calls the candidate a real target, i.e. its
    /// posterior P(real | features) > 0.5 (the more probable of two labels); `None` without one.
    pub fn accepts(&self, category: Category, x: &CandidateFeatures) -> Option<bool> {
        let model = self.models.get(&category)?;
        let row = Array2::from_shape_vec((1, 5), x.0.to_vec()).ok()?;
        Some(model.predict(&row)[0])
    }
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;
    use ferret_components::stubborn::EMBEDDED_STUBBORN_MODEL;

    /// A bed candidate: real ones seen often, confidently, without conflict (more so with
    /// `k`); false ones the reverse.
    pub(in super::super) fn sample(label: bool, k: f64) -> StubbornSample {
        StubbornSample {
            category: Category::Bed,
            features: CandidateFeatures(if label {
                [8.0 + k, 10.0 + k, 0.9, 0.95, 0.0]
            } else {
                [0.9, 1.0, 0.9, 0.9, 0.95]
            }),
            label,
            episode: String::new(),
        }
    }

    /// The classifier fitted on six such samples, alternately real and false.
    pub(in super::super) fn fitted() -> StubbornClassifier {
        let file = StubbornModelFile {
            trained_on: "test".into(),
            alpha: 1.0,
            samples: (0..6).map(|k| sample(k % 2 == 0, k as f64)).collect(),
        };
        StubbornClassifier::fit(&file).unwrap()
    }

    #[test]
    fn the_classifier_separates_what_it_was_trained_on() {
        let nb = fitted();
        let accepts = |c: Category, label: bool, k: f64| nb.accepts(c, &sample(label, k).features);
        assert_eq!(accepts(Category::Bed, true, 3.0), Some(true));
        assert_eq!(accepts(Category::Bed, false, 0.0), Some(false));
        assert_eq!(accepts(Category::Chair, true, 0.0), None);
    }

    #[test]
    fn the_embedded_model_parses_and_fits() {
        let file: StubbornModelFile = ron::from_str(EMBEDDED_STUBBORN_MODEL).unwrap();
        StubbornClassifier::fit(&file).unwrap();
    }
}
