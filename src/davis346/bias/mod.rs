//! DAVIS346 bias generator.
