//! FIR system level synthesis.
