float real() { return 6.0; }
