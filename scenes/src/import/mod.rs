//! Scenes from other simulators' data, converted into ferret's model.
//!
//! - [`procthor`]: ProcTHOR house JSONs (rooms, walls with doors and windows, objects from the
//!   asset database), checked as generated houses are.

pub mod procthor;

pub use procthor::{
    AssetDatabase, ImportError, ImportedHouse, PROCTHOR_TYPES, category_of_procthor_type,
    import_procthor, import_procthor_checked,
};
