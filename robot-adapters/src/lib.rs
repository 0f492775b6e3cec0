//! Status sinks and the Dobot CR adapter. See README.md: they arrive with their own issue.
