//! Parameters in two types, linfa's way: a params struct anyone fills in (public fields,
//! defaults that are the measured best), and [`Checked`], which only its `check()` gives. The
//! functions that do the work take the checked form, so values are validated once, where they
//! are made, and a function cannot be handed values nobody looked at.

use std::ops::Deref;

/// Parameters that can say what is wrong with their values.
pub trait Validate {
    type Error;
    /// Which value is wrong and why, if any is.
    fn validate(&self) -> Result<(), Self::Error>;
}

/// Parameters that passed [`Validate::validate`]. Read through `Deref`; there is no way to
/// change one, and no way to make one but [`Checked::new`] (each params type's `check()`).
#[derive(Debug, Clone, PartialEq)]
pub struct Checked<P>(P);

impl<P: Validate> Checked<P> {
    pub fn new(params: P) -> Result<Self, P::Error> {
        params.validate()?;
        Ok(Self(params))
    }
}

impl<P> Checked<P> {
    /// The values, to change and check again.
    pub fn into_inner(self) -> P {
        self.0
    }
}

/// Parameters whose [`Validate::validate`] checks a `Q` made from them ([`Contains::part`]), so
/// that the checked whole gives the checked part ([`Checked::part`]) without a second check.
/// Implement it only where `validate` checks exactly what `part` returns.
pub trait Contains<Q> {
    fn part(&self) -> Q;
}

impl<P> Checked<P> {
    /// The checked part of checked parameters: checked when they were.
    pub fn part<Q>(&self) -> Checked<Q>
    where
        P: Contains<Q>,
    {
        Checked(self.0.part())
    }
}

impl<P> Deref for Checked<P> {
    type Target = P;
    fn deref(&self) -> &P {
        &self.0
    }
}

impl<P> AsRef<P> for Checked<P> {
    fn as_ref(&self) -> &P {
        &self.0
    }
}

/// Library messages name a parameter that would help as `name` in backticks (the field's name,
/// which the Python package takes as its keyword); a front end writes each as its own option
/// (`--name` for the command line). Identifiers only: other backticked text is left as it is.
pub fn name_parameters(message: &str, as_option: impl Fn(&str) -> String) -> String {
    let mut out = String::with_capacity(message.len());
    let mut rest = message;
    while let Some(open) = rest.find('`') {
        let Some(len) = rest[open + 1..].find('`') else {
            break;
        };
        let name = &rest[open + 1..open + 1 + len];
        out.push_str(&rest[..open]);
        let is_parameter = name.starts_with(|c: char| c.is_ascii_lowercase())
            && name
                .chars()
                .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_');
        if is_parameter {
            out.push_str(&as_option(name));
        } else {
            out.push_str(&rest[open..open + len + 2]);
        }
        rest = &rest[open + len + 2..];
    }
    out.push_str(rest);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Rate(f64);
    impl Validate for Rate {
        type Error = String;
        fn validate(&self) -> Result<(), String> {
            (self.0 > 0.0)
                .then_some(())
                .ok_or(format!("rate {} must be positive", self.0))
        }
    }

    #[test]
    fn parameters_in_backticks_become_options() {
        let flag = |n: &str| format!("--{}", n.replace('_', "-"));
        assert_eq!(
            name_parameters(
                "no pose topic (`pose_topic` or `pose_tf`); see `map info`",
                flag
            ),
            "no pose topic (--pose-topic or --pose-tf); see `map info`"
        );
        assert_eq!(name_parameters("an odd ` quote", flag), "an odd ` quote");
    }

    #[test]
    fn only_valid_values_become_checked() {
        assert_eq!(Checked::new(Rate(2.0)).map(|r| r.into_inner().0), Ok(2.0));
        assert_eq!(
            Checked::new(Rate(-1.0)).map(|r| r.into_inner().0),
            Err("rate -1 must be positive".to_string())
        );
    }
}
