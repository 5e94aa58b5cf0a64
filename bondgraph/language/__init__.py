"""The language: bond graphs of elements joined by (vector) bonds, their symbols and laws, model files, and
the one layer through which a user's text reaches generated text (names.py). Imports only the runtime."""
