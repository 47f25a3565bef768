# pyvisa-sim model of a Keyence LK-G3001 controller on RS-232 (docs/hardware.md §4.2, §5).
#
# Open with pyvisa.ResourceManager("<copy of this file>@sim") — copy it to a temporary
# path per test: pyvisa-sim keeps property state per file path for the whole process.
# Terminators: CR both ways; the client must write with write_termination="\r".
#
# What pyvisa-sim cannot do (tests use an in-process fake for these): case-insensitive
# commands (only the exact upper-case forms below match), echoing the failing command in
# ER,<cmd>,<code> (the error reply here is the fixed "ER,XX,00"), values that change.
#
# Value fields are 8 characters (sign, 7 characters with the decimal point), per the
# manual; hardware.md §6's example "+012.3456" has 9 and is not a valid field.
# The command letters (M0/M1/M2, V/W zero, Q0/R0, SW/SR,CA) are [R]: unverified.
spec: "1.1"

devices:
  LKG3001:
    eom:
      ASRL INSTR:
        q: "\r"
        r: "\r"
    error: "ER,XX,00"
    dialogues:
      - q: "M0"
        r: "M0,+12.3456,-00.0120"
      - q: "M1"
        r: "M1,+12.3456"
      - q: "M2"
        r: "M2,-00.0120"
      - q: "V1"
        r: "V1"
      - q: "V2"
        r: "V2"
      - q: "W1"
        r: "W1"
      - q: "W2"
        r: "W2"
      - q: "Q0"
        r: "Q0"
      - q: "R0"
        r: "R0"
    properties:
      sampling_cycle:  # index into 20, 50, 100, 200, 500, 1000 µs
        default: 2
        getter:
          q: "SR,CA"
          r: "SR,CA,{:+07d}"
        setter:
          q: "SW,CA,+{:d}"
          r: "SW,CA"
          e: "ER,SW,22"
        specs:
          min: 0
          max: 5
          type: int

  # A controller showing every special value field, and silent on anything it does not
  # know (no error reply: the client's timeout path).
  LKG3001_SPECIAL:
    eom:
      ASRL INSTR:
        q: "\r"
        r: "\r"
    dialogues:
      - q: "M0"
        r: "M0,XXXXXXXX,--------"
      - q: "M1"
        r: "M1,+FFFFFFF"
      - q: "M2"
        r: "M2,-FFFFFFF"

resources:
  ASRL1::INSTR:
    device: LKG3001
  ASRL2::INSTR:
    device: LKG3001_SPECIAL
