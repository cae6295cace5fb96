# The two-phase protocol of §3: neffer.protocol.ProtocolConfig defaults.
defaults:
  - base_protocol
  - _self_
