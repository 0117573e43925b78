"""Readers: normalize recordings (MCAP) into one columnar frame table."""
