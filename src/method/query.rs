//! What a query brings to a map, whoever asks: single-image localization and the tracker.

/// What a query brings: its descriptor and, from an image, its compass edge image and signature.
pub struct Query {
    pub raw: Vec<f32>,
    pub edges: Option<Vec<u8>>,
    pub signature: Option<Vec<f32>>,
}

impl Query {
    /// A query of a descriptor alone (from a descriptor log or a caller's array): no image, so no
    /// edge image or signature for the visual compass.
    pub fn of_descriptor(raw: Vec<f32>) -> Self {
        Self {
            raw,
            edges: None,
            signature: None,
        }
    }
}
