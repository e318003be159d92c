// included twice on purpose (X-macro style)
ITEM(__LINE__)
