//! (module arrives with its issue)
