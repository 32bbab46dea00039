//! Persisted operator settings.
