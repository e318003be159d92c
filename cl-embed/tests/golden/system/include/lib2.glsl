float lib2() { return 5.0; }
