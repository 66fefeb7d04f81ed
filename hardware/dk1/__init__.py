"""The SenseGlove DK1: serial driver, byte framer, replaceable frame parser (the shipped one
UNVERIFIED against a real glove), raw recordings, the libsgconnect backend, haptics (inert
until verified) and a fake DK1 on a pseudo-terminal. See docs/glove.md.
"""
