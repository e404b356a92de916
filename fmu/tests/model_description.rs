//! The generated `modelDescription.xml` files read back with the `fmi-schema` crate (a second,
//! independent reader) agree with the variable tables the binary uses; the committed
//! documentation page is the generated one.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use fmi_schema::fmi2::Fmi2ModelDescription;
use fmi_schema::fmi3::Fmi3ModelDescription;
use tramline_fmu::model::Model;
use tramline_fmu::vars::Causality;
use tramline_fmu::xml::{FmiVersion, docs_page, model_description};

fn lower<T: std::fmt::Debug>(x: T) -> String {
    format!("{x:?}").to_lowercase()
}

#[test]
fn fmi2_descriptions_read_back_as_the_tables() {
    for model in Model::ALL {
        let xml = model_description(model, FmiVersion::V2);
        let md: Fmi2ModelDescription = fmi_schema::deserialize(&xml).unwrap();
        assert_eq!(md.fmi_version, "2.0");
        assert_eq!(md.guid, model.guid());
        let cs = md.co_simulation.as_ref().unwrap();
        assert_eq!(cs.model_identifier, model.identifier());
        assert_eq!(cs.can_handle_variable_communication_step_size, Some(true));
        assert_eq!(cs.can_get_and_set_fmu_state, Some(true));
        assert_eq!(md.default_experiment.as_ref().unwrap().step_size, Some(0.1));
        let table = model.table();
        assert_eq!(md.model_variables.variables.len(), table.len());
        for (sv, v) in md.model_variables.variables.iter().zip(table) {
            assert_eq!(sv.name, v.name);
            assert_eq!(sv.value_reference, v.vr);
            assert_eq!(lower(&sv.causality), v.causality.as_str(), "{}", v.name);
            assert_eq!(
                sv.variability.as_ref().map(lower).as_deref(),
                Some(v.variability.as_str()),
                "{}",
                v.name
            );
        }
        let outputs: Vec<u32> = table
            .iter()
            .filter(|v| v.causality == Causality::Output)
            .map(|v| v.vr + 1)
            .collect();
        let listed: Vec<u32> = md
            .model_structure
            .outputs
            .unknowns
            .iter()
            .map(|u| u.index)
            .collect();
        assert_eq!(listed, outputs);
        let initial: Vec<u32> = md
            .model_structure
            .initial_unknowns
            .unknowns
            .iter()
            .map(|u| u.index)
            .collect();
        assert_eq!(initial, outputs);
    }
}

#[test]
fn fmi3_descriptions_read_back_as_the_tables() {
    for model in Model::ALL {
        let xml = model_description(model, FmiVersion::V3);
        // fmi-schema 0.8 does not know the `unit` attribute of a Float64 variable, which the
        // FMI 3.0 schema allows (fmpy's XSD validation accepts it): check the units here
        // and read the rest without them.
        let mut stripped = xml.clone();
        for v in model.table() {
            if let Some(u) = v.unit {
                let attr = format!(" unit=\"{u}\"");
                let line = xml
                    .lines()
                    .find(|l| l.contains(&format!("name=\"{}\"", v.name)))
                    .unwrap();
                assert!(line.contains(&attr), "{line}");
                stripped = stripped.replace(line, &line.replace(&attr, ""));
            }
        }
        let md: Fmi3ModelDescription = fmi_schema::deserialize(&stripped).unwrap();
        assert_eq!(md.fmi_version, "3.0");
        assert_eq!(md.instantiation_token, model.guid());
        assert!(md.co_simulation.is_some());
        assert_eq!(md.default_experiment.as_ref().unwrap().step_size, Some(0.1));
        let table = model.table();
        assert_eq!(md.model_variables.len(), table.len());
        let mut seen = 0;
        for v in table {
            let var = md.model_variables.find_by_name(v.name).unwrap();
            assert_eq!(var.value_reference(), v.vr, "{}", v.name);
            assert_eq!(lower(var.causality()), v.causality.as_str(), "{}", v.name);
            assert_eq!(
                lower(var.variability()),
                v.variability.as_str(),
                "{}",
                v.name
            );
            seen += 1;
        }
        assert_eq!(seen, table.len());
        let outputs: Vec<u32> = table
            .iter()
            .filter(|v| v.causality == Causality::Output)
            .map(|v| v.vr)
            .collect();
        let listed: Vec<u32> = md
            .model_structure
            .outputs()
            .map(|u| u.value_reference)
            .collect();
        assert_eq!(listed, outputs);
        let initial: Vec<u32> = md
            .model_structure
            .initial_unknowns()
            .map(|u| u.value_reference)
            .collect();
        assert_eq!(initial, outputs);
        // Exactly one independent variable: time, value reference 0.
        let independent: Vec<&str> = table
            .iter()
            .filter(|v| v.causality == Causality::Independent)
            .map(|v| v.name)
            .collect();
        assert_eq!(independent, ["time"]);
    }
}

#[test]
fn the_committed_docs_page_is_the_generated_one() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/fmu.md");
    let committed = std::fs::read_to_string(path).unwrap();
    assert!(
        committed == docs_page(),
        "docs/fmu.md is stale: run `cargo run -p tramline-fmu -- --docs docs/fmu.md`"
    );
    for name in [
        "deadband_deg",
        "compass_valid",
        "true_north_m",
        "| 5 | fault |",
    ] {
        assert!(committed.contains(name), "{name}");
    }
}
