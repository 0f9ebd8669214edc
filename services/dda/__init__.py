"""DDA solid unit (Shi 1992; paper section 2.2, Eq. 10-23): polygon blocks, contacts, open-close."""
