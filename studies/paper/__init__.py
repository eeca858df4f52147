"""The paper's studies: Section 4 of Yao (2022)."""
