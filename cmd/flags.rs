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
    omniloc::params::name_parameters(message, flag)
}

#[cfg(test)]
mod tests {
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
