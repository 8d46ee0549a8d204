use std::fmt;

use crate::WireError;

/// A validated robot (or fleet) identifier: 1 to 64 characters of `[A-Za-z0-9_-]`,
/// so it is safe inside key expressions and iceoryx2 service names.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct RobotId(String);

impl RobotId {
    pub const MAX_LEN: usize = 64;

    pub fn new(id: impl Into<String>) -> Result<Self, WireError> {
        let id = id.into();
        let ok = !id.is_empty()
            && id.len() <= Self::MAX_LEN
            && id
                .bytes()
                .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-');
        if ok {
            Ok(Self(id))
        } else {
            Err(WireError::RobotId(id.chars().take(80).collect()))
        }
    }

    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl fmt::Display for RobotId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::str::FromStr for RobotId {
    type Err = WireError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        RobotId::new(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_are_checked() {
        assert!(RobotId::new("robot_0-A").is_ok());
        for bad in ["", "a/b", "a*", "é", &"x".repeat(65)] {
            assert!(RobotId::new(bad).is_err(), "{bad:?}");
        }
    }
}
