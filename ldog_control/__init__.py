"""Whole-body control of LittleDog: QR floating-base inverse dynamics (paper Sec. II-III)."""
