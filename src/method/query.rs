//! What a query brings to a map, whoever asks: single-image localization and the tracker.

/// What a query brings: its descriptor and, from an image, its compass edge image and signature.
pub struct Query {
    pub raw: Vec<f32>,
    pub edges: Option<Vec<u8>>,
    pub signature: Option<Vec<f32>>,
}
