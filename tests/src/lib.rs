//! End-to-end tests across the Tramline crates live in `tests/tests/`; the Python suites in
//! `tests/python/`.
