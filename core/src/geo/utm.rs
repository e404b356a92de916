//! WGS84 ↔ UTM by the Krüger series (to be written).
