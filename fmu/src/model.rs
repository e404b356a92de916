//! The two models: names, tables and the GUID / instantiation token that ties a
//! `modelDescription.xml` to this binary.

use crate::vars::{CONTROLLER, PLANT, Var};

/// One of the two models the library implements.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Model {
    /// The autopilot step.
    Controller,
    /// The simulated robot and sensors.
    Plant,
}

impl Model {
    /// Both models.
    pub const ALL: [Model; 2] = [Model::Controller, Model::Plant];

    /// The short name (`controller`, `plant`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Controller => "controller",
            Self::Plant => "plant",
        }
    }

    /// The model identifier: the shared library's name in the FMU and the FMI 2
    /// `modelIdentifier`.
    pub fn identifier(self) -> &'static str {
        match self {
            Self::Controller => "tramline_controller",
            Self::Plant => "tramline_plant",
        }
    }

    /// The model's variable table.
    pub fn table(self) -> &'static [Var] {
        match self {
            Self::Controller => CONTROLLER,
            Self::Plant => PLANT,
        }
    }

    /// A one-line description.
    pub fn description(self) -> &'static str {
        match self {
            Self::Controller => {
                "Tramline autopilot: compass calibration, Kalman filter (RTK GPS + compass) and the paper's angular correction, one leg at a time"
            }
            Self::Plant => {
                "Tramline field robot: skid-steer drive, terrain, command latency, RTK GPS and HMR3000 compass models, seeded"
            }
        }
    }

    /// The GUID (FMI 2) and instantiation token (FMI 3): a hash of the crate version, the
    /// model and every table entry, so a description of another build or table is refused.
    pub fn guid(self) -> String {
        // FNV-1a, 128 bits: stable across builds and platforms.
        let mut h: u128 = 0x6c62_272e_07bb_0142_62b8_2175_6295_c58d;
        let mut eat = |s: &str| {
            for b in s.bytes().chain([0u8]) {
                h ^= u128::from(b);
                h = h.wrapping_mul(0x0000_0000_0100_0000_0000_0000_0000_013b);
            }
        };
        eat(env!("CARGO_PKG_VERSION"));
        eat(self.identifier());
        for v in self.table() {
            eat(&format!("{v:?}"));
        }
        let x = format!("{h:032x}");
        format!(
            "{{{}-{}-{}-{}-{}}}",
            &x[0..8],
            &x[8..12],
            &x[12..16],
            &x[16..20],
            &x[20..32]
        )
    }

    /// The model whose GUID / token is `token`.
    pub fn from_guid(token: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|m| m.guid() == token)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn guids_differ_and_are_recognised() {
        let c = Model::Controller.guid();
        let p = Model::Plant.guid();
        assert_ne!(c, p);
        assert_eq!(c.len(), 38);
        assert_eq!(Model::from_guid(&c), Some(Model::Controller));
        assert_eq!(Model::from_guid(&p), Some(Model::Plant));
        assert_eq!(
            Model::from_guid("{00000000-0000-0000-0000-000000000000}"),
            None
        );
    }
}
