float lib() { return 4.0; }
