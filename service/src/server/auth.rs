//! The bearer-token check every call goes through, before any state is touched, comparing
//! tokens in time that does not depend on where they differ.

use std::sync::Arc;

use tonic::{Request, Status};

/// True when `given` equals `expected`, in time that depends only on `expected`'s length.
fn same_token(given: &[u8], expected: &[u8]) -> bool {
    let mut difference = given.len() ^ expected.len();
    for (k, e) in expected.iter().enumerate() {
        difference |= usize::from(given.get(k).copied().unwrap_or(0) ^ e);
    }
    std::hint::black_box(difference) == 0
}

/// The interceptor: with a token, every call must carry `authorization: Bearer TOKEN`.
pub(crate) fn authenticate(token: Option<Arc<str>>) -> impl Fn(Request<()>) -> Result<Request<()>, Status> + Clone {
    move |request: Request<()>| {
        let Some(token) = &token else { return Ok(request) };
        let given = request.metadata().get("authorization").map(|v| v.as_bytes()).unwrap_or_default();
        match given.strip_prefix(b"Bearer ") {
            Some(t) if same_token(t, token.as_bytes()) => Ok(request),
            _ => Err(Status::unauthenticated("a valid `authorization: Bearer TOKEN` is required")),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tokens_match_only_when_equal() {
        assert!(same_token(b"s3cret", b"s3cret"));
        for other in [&b"s3cre"[..], b"s3cret!", b"S3cret", b"", b"s3cret\0"] {
            assert!(!same_token(other, b"s3cret"), "{other:?}");
        }
        let check = authenticate(Some("s3cret".into()));
        let mut request = Request::new(());
        request.metadata_mut().insert("authorization", "Bearer s3cret".parse().expect("header"));
        assert!(check(request).is_ok());
        let mut request = Request::new(());
        request.metadata_mut().insert("authorization", "Bearer wrong".parse().expect("header"));
        assert_eq!(check(request).expect_err("refused").code(), tonic::Code::Unauthenticated);
        assert!(check(Request::new(())).is_err());
    }
}
