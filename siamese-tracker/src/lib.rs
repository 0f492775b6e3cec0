//! The Siamese RPN tracker (machine and HMI). See README.md: it arrives with its own issue.
