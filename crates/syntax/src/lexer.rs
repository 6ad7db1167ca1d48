//! Tokens. (being written)
