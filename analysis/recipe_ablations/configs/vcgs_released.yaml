preset: small
