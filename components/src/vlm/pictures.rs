//! The pictures a VLM request carries: a sensor view with its per-pixel ground truth, and a
//! top-view map with its drawn visual prompts (TopV-Nav).

use ferret_scenes::{Category, RoomType};
use serde::{Deserialize, Serialize};

/// A picture attached to a request: the sensor's RGB as a model receives it, with the
/// ground truth of each pixel (what it shows). Only the simulated backend reads the ground
/// truth, and only for the pixels of this picture.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct VlmView {
    /// Width (px).
    pub width: u32,
    /// Height (px).
    pub height: u32,
    /// Camera heading, Habitat yaw (rad, counter-clockwise from −z).
    pub yaw: f32,
    /// Row-major sRGB, 3 bytes a pixel.
    pub rgb: Vec<u8>,
    /// Planar depth per pixel (m, 0 = no return).
    pub depth: Vec<f32>,
    /// The category of the object seen at each pixel.
    pub category: Vec<Option<Category>>,
    /// The room whose floor or walls each pixel shows.
    pub room: Vec<Option<RoomType>>,
}

impl VlmView {
    /// Pixels in the picture.
    pub fn pixels(&self) -> usize {
        (self.width * self.height) as usize
    }
}

/// A pixel box `[u0, v0, u1, v1)` of a view.
pub type PixelBox = [u32; 4];

/// A numbered key-area marker drawn on a top-view map (TopV-Nav).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MapMarker {
    /// Its number on the picture.
    pub id: u32,
    /// Centre in picture pixels `(x, y)`.
    pub px: [f32; 2],
    /// Frontier cells in its area.
    pub frontier_cells: u32,
}

/// An object box drawn with its text label on a top-view map.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MapObject {
    /// The label drawn.
    pub category: Category,
    /// Centre in picture pixels `(x, y)`.
    pub px: [f32; 2],
}

/// A top-view map picture with its visual prompts, and the legend of what was drawn on it.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TopViewMap {
    /// Width (px).
    pub width: u32,
    /// Height (px).
    pub height: u32,
    /// Row-major sRGB, 3 bytes a pixel.
    pub rgb: Vec<u8>,
    /// Map scale (m per picture pixel).
    pub metres_per_px: f32,
    /// The agent in picture pixels `(x, y)`.
    pub agent_px: [f32; 2],
    /// Numbered key-area markers.
    pub markers: Vec<MapMarker>,
    /// Labelled object boxes.
    pub objects: Vec<MapObject>,
    /// Per pixel: whether it shows unexplored space (the colour the legend names "unknown").
    pub unknown: Vec<bool>,
}
