# The default scenario: the hover scenario as it is.
version: 1
extends: hover
