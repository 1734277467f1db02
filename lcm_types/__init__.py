"""LCM message definitions (package cheetah_lcm) and their generated Python bindings.

Only lcm_types.wire and the edge modules that translate messages to typed values import the
generated types; everything else works on plain values.
"""
