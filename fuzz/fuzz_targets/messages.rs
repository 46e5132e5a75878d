#![no_main]
// One message of every kind omniloc decodes, in every encoding: ROS 2 CDR, ROS 1, Foxglove
// protobuf and JSON. The first byte picks the kind and the encoding; the rest is the message.
use libfuzzer_sys::fuzz_target;
use omniloc_core::recording::messages::{decode, to_jpeg, Decoded, Kind};
use omniloc_core::recording::Encoding;

const KINDS: [Kind; 11] = [
    Kind::CompressedImage,
    Kind::RawImage,
    Kind::Odometry,
    Kind::PoseStamped,
    Kind::PoseWithCovarianceStamped,
    Kind::TfMessage,
    Kind::FoxgloveCompressedImage,
    Kind::FoxgloveRawImage,
    Kind::FoxglovePoseInFrame,
    Kind::FoxglovePosesInFrame,
    Kind::FoxgloveFrameTransforms,
];

fuzz_target!(|data: &[u8]| {
    let Some((&pick, message)) = data.split_first() else {
        return;
    };
    let kind = KINDS[usize::from(pick % 11)];
    let encoding = match (pick / 11) % 4 {
        0 => Encoding::Cdr,
        1 => Encoding::Ros1,
        2 => Encoding::Protobuf,
        _ => Encoding::Json,
    };
    // A decoded image goes on to where ingest takes it: JPEG checked, PNG and raw re-encoded.
    if let Ok(Decoded::Image { image, .. }) = decode(kind, &encoding, message) {
        let _ = to_jpeg(image);
    }
});
