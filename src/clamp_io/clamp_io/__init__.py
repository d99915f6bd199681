"""clamp_io: I/O rack: 12-bit ADC/DAC, 1 kHz telegrams with the 1 ms delay scheme, the topic table of the project."""
