//! The DAVIS346 event-word stream (bulk endpoint 0x82): decoder and encoder.
