"""The caption language: one tokenizer, a vocabulary file, the parser and the grading of captions."""
