//! The library names a wrong value by its parameter (`particles 10: between 50 and 200000`);
//! the command line says which flag sets it.

/// `min_confidence 2: ...` becomes `--min-confidence 2: ...`: the message's first word is the
/// parameter, whose flag has the same name with dashes.
pub fn flag_error(e: impl std::fmt::Display) -> anyhow::Error {
    let message = e.to_string();
    let (name, rest) = message.split_at(message.find(' ').unwrap_or(message.len()));
    anyhow::anyhow!("{}{rest}", flag(name))
}

/// The command line's flag of a library parameter.
fn flag(name: &str) -> String {
    format!("--{}", name.replace('_', "-"))
}

/// A library message with its parameters (`name`) written as this command line's flags.
pub fn with_flags(message: &str) -> String {
    omniloc_core::params::name_parameters(message, flag)
}

/// An error and its causes in one line, each said once: the library's errors name their cause in
/// their own message (so that they read whole on their own, in Python too) and also keep it as
/// their source, so a cause already in the text is not added again.
pub fn error_chain(error: &anyhow::Error) -> String {
    let mut line = String::new();
    for cause in error.chain() {
        let text = cause.to_string();
        if line.is_empty() {
            line = text;
        } else if !line.contains(&text) {
            line.push_str(": ");
            line.push_str(&text);
        }
    }
    line
}

/// The rough classifiers as flags take them: by name, each with its own line in `--help`
/// (from the registry, so a new classifier is listed without an edit here).
pub fn rough_kinds(
) -> impl clap::builder::TypedValueParser<Value = omniloc_method::rough::RoughKind> {
    use clap::builder::{PossibleValue, PossibleValuesParser, TypedValueParser};
    use omniloc_method::rough::RoughKind;
    PossibleValuesParser::new(
        RoughKind::all().map(|k| PossibleValue::new(k.name()).help(k.classifier().about)),
    )
    .try_map(|name| name.parse::<RoughKind>())
}

#[cfg(test)]
mod tests {
    #[test]
    fn an_error_chain_says_each_cause_once() {
        #[derive(Debug, thiserror::Error)]
        #[error("frame 3: {why}")]
        struct Framed {
            #[source]
            why: std::io::Error,
        }
        let inner = || std::io::Error::other("1 colour component");
        let e = anyhow::Error::new(Framed { why: inner() }).context("night.mcap");
        assert_eq!(
            super::error_chain(&e),
            "night.mcap: frame 3: 1 colour component"
        );
        // A cause the message does not name is still said.
        let e = anyhow::Error::new(inner()).context("night.mcap");
        assert_eq!(super::error_chain(&e), "night.mcap: 1 colour component");
    }

    #[test]
    fn the_parameter_becomes_its_flag() {
        assert_eq!(
            super::flag_error("min_confidence 2: a probability").to_string(),
            "--min-confidence 2: a probability"
        );
        assert_eq!(
            super::flag_error("thin -1: metres").to_string(),
            "--thin -1: metres"
        );
    }
}
