// dos line ends
float dos() { return 3.0; }
